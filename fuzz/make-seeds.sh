#!/usr/bin/env bash
# Seed corpora for the fuzz targets: small valid files of each format,
# written by volshade itself (and real DICOM slices when VOLSHADE_DATA is set).
set -euo pipefail
cd "$(dirname "$0")"
bin=../target/release/volshade
[ -x "$bin" ] || (cd .. && cargo build --release -p volshade-cli)
sep='--volshade-next-file--'
shape="sphere:size=6,5,4,supersample=2"
for t in nifti:nii nifti_gz:nii.gz nrrd:nrrd metaimage:mha den:den; do
  name=${t%%:*}; ext=${t#*:}
  mkdir -p corpus/$name
  $bin convert "$shape" -o corpus/$name/sphere.$ext
done
# Detached headers: HEADER, the separator, DATA; the header names d.raw.
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
for t in nrrd_detached:nhdr metaimage_detached:mhd; do
  name=${t%%:*}; ext=${t#*:}
  mkdir -p corpus/$name
  $bin convert "$shape" -o "$tmp/v.$ext"
  { sed -e "s/^data file: .*/data file: d.raw/" -e "s/^ElementDataFile = .*/ElementDataFile = d.raw/" "$tmp/v.$ext"
    printf '%s' "$sep"; cat "$tmp/v.$ext.raw"; } > corpus/$name/sphere
done
# Raw: 13 bytes of layout (6x5x4 u8, little endian, no skip), then the samples.
mkdir -p corpus/raw
{ printf '\x06\x00\x05\x00\x04\x00\x00\x00\x00\x00\x00\x00\x00'; cat "$tmp/v.nhdr.raw"; } > corpus/raw/sphere
mkdir -p corpus/dicom corpus/dicom_dir
if [ -n "${VOLSHADE_DATA:-}" ]; then
  cp "$VOLSHADE_DATA/cardiac-cine/explicit_little.dcm" "$VOLSHADE_DATA/mr-dicom-series/brain_001.dcm" corpus/dicom/
  { cat "$VOLSHADE_DATA/mr-dicom-series/brain_001.dcm"; printf '%s' "$sep"
    cat "$VOLSHADE_DATA/mr-dicom-series/brain_002.dcm"; printf '%s' "$sep"
    cat "$VOLSHADE_DATA/mr-dicom-series/brain_003.dcm"; } > corpus/dicom_dir/three-slices
fi
