#!/usr/bin/env bash
# Seeds the corpora of the fuzz targets: the front end's from the examples, the diagnostic
# tests and fuzz/seeds/; the whole pipeline's from the diagnostic tests and fuzz/seeds/ (small
# variants of the examples and test models, which fit its 16 MiB budget: the full-size
# examples would stop at the front end and take seconds each).
# Usage: bash fuzz/seed.sh   (idempotent; fuzz/corpus/ is git-ignored)
set -euo pipefail
cd "$(dirname "$0")/.."
seed() {
    local target=$1
    shift
    mkdir -p "fuzz/corpus/$target"
    for f in "$@"; do
        cp "$f" "fuzz/corpus/$target/$(basename "$(dirname "$f")")_$(basename "$f")"
    done
}
seed front_end examples/*.hyb tests/diagnostics/*.hyb fuzz/seeds/*.hyb
seed pipeline tests/diagnostics/*.hyb fuzz/seeds/*.hyb
echo "seeded: $(ls fuzz/corpus/front_end | wc -l) front_end, $(ls fuzz/corpus/pipeline | wc -l) pipeline files"
