add_subdirectory(support)
add_subdirectory(geometry)
add_subdirectory(io)
add_subdirectory(control)
add_subdirectory(kinematics)
add_subdirectory(elasto)
add_subdirectory(haptics)
add_subdirectory(mechanics)
add_subdirectory(runtime)
add_subdirectory(apps)
add_subdirectory(sim)
add_subdirectory(console)
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/transport/CMakeLists.txt)
  add_subdirectory(transport)
endif()

# The web console: Vitest unit tests and the end-to-end test in Debian's
# chromium against `palpa sim --ui` (web/e2e/console.e2e.mjs). scripts/setup.sh
# installs the npm packages and builds web/dist first.
option(PALPA_WEB_TESTS "Register the web console's tests (needs npm and web/node_modules)" ON)
find_program(PALPA_NPM npm)
if(PALPA_WEB_TESTS AND PALPA_NPM AND EXISTS ${PROJECT_SOURCE_DIR}/web/node_modules)
  add_test(NAME web.unit COMMAND ${PALPA_NPM} test --silent WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}/web)
  # At the defaults a user gets (no --set): the page open for 60 s, then the
  # whole flow (about 2.5 min in all). Alone (RUN_SERIAL): it runs in real
  # time with the browser on the same cores, as a user runs it.
  add_test(NAME web.e2e
    COMMAND ${PALPA_NPM} run --silent e2e -- --palpa $<TARGET_FILE:palpa> --shots ${PROJECT_BINARY_DIR}/e2e-shots
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}/web)
  set_tests_properties(web.e2e PROPERTIES RUN_SERIAL TRUE TIMEOUT 400)
elseif(PALPA_WEB_TESTS)
  message(STATUS "web console tests not registered: npm or web/node_modules missing (run scripts/setup.sh)")
endif()
