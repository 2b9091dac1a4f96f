#!/usr/bin/env bash
# Formatting and static checks for palpa's own C++ sources.
#   scripts/lint.sh               check formatting, then run clang-tidy
#   scripts/lint.sh --format-only check formatting only (CI)
#   scripts/lint.sh --fix         reformat in place
#   scripts/lint.sh --tidy        clang-tidy only (needs build/compile_commands.json)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
mapfile -t files < <(git ls-files '*.cpp' '*.hpp' '*.h' '*.cc')
mode="${1:-all}"
case "$mode" in
  --fix)
    clang-format -i "${files[@]}"
    exit 0 ;;
  --format-only|all)
    if ! clang-format --dry-run --Werror "${files[@]}" 2>/tmp/palpa-format.log; then
      echo "lint: files are not formatted (run scripts/lint.sh --fix):" >&2
      grep -oE '^[^:]+\.(cpp|hpp|h|cc)' /tmp/palpa-format.log | sort -u >&2
      exit 1
    fi
    echo "lint: formatting ok (${#files[@]} files)"
    [[ "$mode" == "--format-only" ]] && exit 0 ;;
  --tidy) ;;
  *) echo "usage: scripts/lint.sh [--fix|--format-only|--tidy]" >&2; exit 2 ;;
esac
build="${PALPA_BUILD_DIR:-build}"
[[ -f "$build/compile_commands.json" ]] || { echo "lint: run scripts/setup.sh first ($build/compile_commands.json missing)" >&2; exit 1; }
mapfile -t sources < <(git ls-files 'src/*.cpp' 'apps/*.cpp')
# clang-tidy on every unit, except those whose preprocessed text (the unit and
# every header it includes), .clang-tidy and clang-tidy version are those of
# an earlier clean check (scripts/tidy_cached.py says why that is sound); any
# finding fails the check.
python3 scripts/tidy_cached.py "$build" "${sources[@]}" || { echo "lint: clang-tidy found problems" >&2; exit 1; }
echo "lint: clang-tidy ok (${#sources[@]} files)"
