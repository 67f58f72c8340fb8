#!/usr/bin/env bash
# Creates .venv (Python 3.13 + bpy 5.3, or Python 3.11 + bpy 4.5 where 3.13 is missing) with the
# dependencies declared in pyproject.toml. With --lts it also creates .venv-lts (Python 3.11 +
# bpy 4.2, the oldest Blender the add-on supports) for the second test run, and installs
# Debian's chromium (the report test opens the HTML page in it) when it is missing and apt-get
# can be used, and the Khronos glTF validator (npm) into .gltf-validator when npm is there.
# Safe to run again: an environment that already has its packages is left as it is.
set -euo pipefail
cd "$(dirname "$0")"

find_python() {  # find_python 3.13 -> path of a python3.13 from PATH, pyenv or the usual places
    local version=$1 candidate
    for candidate in "$(command -v "python$version" 2>/dev/null || true)" \
        "${PYENV_ROOT:-$HOME/.pyenv}"/versions/"$version"*/bin/python \
        /usr/local/bin/"python$version" /usr/bin/"python$version"; do
        if [ -x "$candidate" ] && "$candidate" -c "import sys; assert sys.version_info[:2] == tuple(map(int, '$version'.split('.')))" 2>/dev/null; then
            echo "$candidate"
            return 0
        fi
    done
    return 1
}

make_env() {  # make_env DIR PYTHON EXTRA
    local folder=$1 python=$2 extra=$3 stamp
    stamp="$folder/.installed-$(sha256sum pyproject.toml | cut -c1-16)-$extra"
    [ -f "$stamp" ] && return 0
    echo "setting up $folder with $("$python" --version) (extra: $extra)" >&2
    [ -x "$folder/bin/python" ] || "$python" -m venv "$folder"
    "$folder/bin/python" -m pip install --quiet --upgrade pip
    "$folder/bin/python" - "$extra" >"$folder/requirements.txt" <<'PY'
import sys, tomllib
project = tomllib.load(open("pyproject.toml", "rb"))["project"]
print("\n".join(project["dependencies"] + project["optional-dependencies"][sys.argv[1]]))
PY
    "$folder/bin/python" -m pip install --quiet -r "$folder/requirements.txt"
    rm -f "$folder"/.installed-*
    touch "$stamp"
}

install_gltf_validator() {  # the Khronos glTF validator (npm) into .gltf-validator, for the glTF tests
    local folder=.gltf-validator version=2.0.0-dev.3.10
    grep -qs "\"version\": \"$version\"" "$folder/node_modules/gltf-validator/package.json" && return 0
    if ! command -v npm >/dev/null; then
        echo "warning: npm not found: the glTF validator tests will be skipped" >&2
        return 0
    fi
    echo "installing gltf-validator $version into $folder" >&2
    npm install --prefix "$folder" --no-audit --no-fund --silent "gltf-validator@$version" >&2 ||
        echo "warning: could not install gltf-validator; the glTF validator tests will be skipped" >&2
}

main_python=$(find_python 3.13 || find_python 3.11) || { echo "error: need Python 3.13 or 3.11 (pyenv install 3.13)" >&2; exit 1; }
make_env .venv "$main_python" test
install_gltf_validator
if [ "${1:-}" = "--lts" ]; then
    lts_python=$(find_python 3.11) || { echo "error: --lts needs Python 3.11 (pyenv install 3.11)" >&2; exit 1; }
    make_env .venv-lts "$lts_python" test-lts
    if ! command -v chromium >/dev/null && command -v apt-get >/dev/null && [ "$(id -u)" = 0 ]; then
        echo "installing chromium for the report test" >&2
        (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null) ||
            echo "warning: could not install chromium; the report's browser test will be skipped" >&2
    fi
fi
