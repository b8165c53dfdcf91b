# Shared helpers for the SITL build scripts (sourced, not run).
# Each repository comes from a bare git mirror at $MIRRORS/<owner>+<name>/repo (the layout the
# session's fetch tool creates). Nothing is downloaded here except Python packages from PyPI.
set -euo pipefail

die() { echo "error: $*" >&2; exit 1; }

# mirror_dir OWNER/NAME -> path of the bare mirror, or exit naming the repository to fetch.
mirror_dir() {
    local repo="$1" dir="$MIRRORS/${1/\//+}/repo"
    [ -d "$dir" ] || die "mirror of $repo missing at $dir: fetch github:$repo first"
    echo "$dir"
}

# checkout_present OWNER/NAME COMMIT DEST
# Check COMMIT of the mirror out into DEST (a git work tree whose origin is the mirror). Blobs that
# the mirror lacks (large binaries some public copies omit) are skipped and listed, not fatal.
checkout_present() {
    local repo="$1" commit="$2" dest="$3" mirror
    mirror="$(mirror_dir "$repo")"
    git -C "$mirror" rev-parse --verify -q "$commit^{commit}" >/dev/null \
        || die "commit $commit not in the mirror of $repo ($mirror): fetch github:$repo again"
    local full; full="$(git -C "$mirror" rev-parse "$commit^{commit}")"
    if [ "$(cat "$dest/.git/sitl-checkout-done" 2>/dev/null)" = "$full" ]; then
        echo "  $dest already at $commit"; return 0
    fi
    rm -rf "$dest"; mkdir -p "$dest"
    git -C "$dest" init -q
    git -C "$dest" remote add origin "$mirror"
    # Borrow the mirror's objects (no fetch: a fetch fails on a mirror with absent blobs).
    echo "$mirror/objects" > "$dest/.git/objects/info/alternates"
    git -C "$dest" update-ref HEAD "$full"
    git -C "$dest" read-tree HEAD
    # Index lines are "mode sha stage<TAB>path"; paths may hold spaces.
    local missing
    local listing="$dest/.git/sitl-index.txt"
    git -C "$dest" ls-files -s | awk -F'\t' '{split($1, a, " "); if (a[1] != "160000") print a[2] "\t" $2}' > "$listing"
    missing="$(cut -f1 "$listing" | git -C "$dest" cat-file --batch-check='%(objecttype)' \
        | paste - "$listing" | awk -F'\t' '$1 ~ / missing$/ {print $3}')"
    if [ -n "$missing" ]; then
        echo "  $repo: $(echo "$missing" | wc -l) file(s) absent from the mirror, not checked out:"
        printf '%s\n' "$missing" | sed 's/^/    /'
        printf '%s\n' "$missing" | git -C "$dest" update-index --force-remove --stdin
    fi
    git -C "$dest" checkout-index -a -f
    echo "$full" > "$dest/.git/sitl-checkout-done"
    echo "  $repo @ $commit -> $dest"
}

# make_venv DIR PKG... : a Python venv with the listed packages (skipped when already complete).
make_venv() {
    local dir="$1"; shift
    if [ ! -x "$dir/bin/python" ]; then python3 -m venv "$dir"; fi
    "$dir/bin/python" -m pip install -q --upgrade pip >/dev/null
    "$dir/bin/python" -m pip install -q "$@"
}
