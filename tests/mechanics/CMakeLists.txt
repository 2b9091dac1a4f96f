# The mechanics layer: FEM closed forms, convex-probe contact.
palpa_add_test(test_mechanics_fem SOURCES test_fem.cpp DEPS palpa::mechanics)
