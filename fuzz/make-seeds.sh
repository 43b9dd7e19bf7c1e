#!/usr/bin/env bash
# Seed corpora for the fuzz targets: small valid files of each format,
# written by volshade itself (and one synthetic DICOM slice from the tests).
set -euo pipefail
cd "$(dirname "$0")"
bin=../target/release/volshade
[ -x "$bin" ] || (cd .. && cargo build --release -p volshade-cli)
for t in nifti:nii nifti_gz:nii.gz nrrd:nrrd metaimage:mha den:den; do
  name=${t%%:*}; ext=${t#*:}
  mkdir -p corpus/$name
  $bin convert "sphere:size=6,5,4,supersample=2" -o corpus/$name/sphere.$ext
done
mkdir -p corpus/dicom
if [ -n "${VOLSHADE_DATA:-}" ]; then
  cp "$VOLSHADE_DATA/cardiac-cine/explicit_little.dcm" "$VOLSHADE_DATA/mr-dicom-series/brain_001.dcm" corpus/dicom/ 2>/dev/null || true
fi
