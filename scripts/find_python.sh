#!/usr/bin/env bash
# Print the path of a CPython >= 3.12 (LeRobot 0.6 requires it): PATH first, then pyenv.
set -u
ok() { "$1" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 12) else 1)' >/dev/null 2>&1; }
for name in python3.12 python3 python3.13 python; do
    p=$(command -v "$name" 2>/dev/null) || continue
    if ok "$p"; then echo "$p"; exit 0; fi
done
if command -v pyenv >/dev/null 2>&1; then
    root=$(pyenv root)
    # 3.12 first: the version LeRobot 0.6 and this project are tested on.
    for p in $(ls -d "$root"/versions/3.12*/bin/python3 2>/dev/null | sort -V -r) \
             $(ls -d "$root"/versions/3.1[3-9]*/bin/python3 2>/dev/null | sort -V); do
        if ok "$p"; then echo "$p"; exit 0; fi
    done
fi
echo "error: no Python >= 3.12 found on PATH or in pyenv; install one (e.g. 'pyenv install 3.12') and retry" >&2
exit 1
