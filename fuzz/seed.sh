#!/usr/bin/env bash
# Seeds the corpora of the fuzz targets from the examples and the diagnostic tests.
# Usage: bash fuzz/seed.sh   (idempotent; fuzz/corpus/ is git-ignored)
set -euo pipefail
cd "$(dirname "$0")/.."
for target in front_end pipeline; do
    mkdir -p "fuzz/corpus/$target"
    for f in examples/*.hyb tests/diagnostics/*.hyb; do
        cp "$f" "fuzz/corpus/$target/$(basename "$(dirname "$f")")_$(basename "$f")"
    done
done
echo "seeded: $(ls fuzz/corpus/pipeline | wc -l) files per target"
