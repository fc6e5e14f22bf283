#!/usr/bin/env bash
# Streamed encodes of one volume read from each input format, beside the
# raw-file encode of the same volume: the "Input formats" figures of
# docs/BENCHMARKS.md.
#
# Usage: benches/formats.sh TETRALOD_BINARY OUT_DIR
#   N=256 for a 256³ volume instead of 512³.
#   PYTHON=interpreter with numpy, tifffile, zarr 2, pydicom, vtk and mrcfile
#   (default python3):
#     python3 -m venv /tmp/fv && /tmp/fv/bin/pip install numpy tifffile "zarr<3" pydicom vtk mrcfile
#
# Writes the mixing layer (`tetralod synth mixing`, u8) as a raw file, then
# converts it with tifffile, zarr-python and pydicom into a multi-page TIFF
# (uncompressed), a folder of single-page TIFF slices, an OME-Zarr 0.4
# image (Zarr v2, chunks 64³, zstd) and a DICOM series (explicit VR little
# endian, 8-bit), and writes a MetaImage header naming the raw file (`.mhd`),
# a zlib-compressed MetaImage (`.mha`, Python's zlib at level 6, as ITK
# writes it), a binary legacy VTK file (`SCALARS unsigned_char`), a VTK XML
# image (`vtkXMLImageDataWriter`: appended raw, zlib blocks, as ParaView
# saves one), a NumPy array (`numpy.save`) and a gzipped MRC map (`mrcfile`,
# as EMDB distributes maps); every one has spacing 1 and origin 0, as the
# raw file.
# Each is encoded streamed (`encode INPUT --streaming --integer`, default
# memory limit), timed as a whole process with /usr/bin/time (wall seconds,
# peak RSS), and its store compared byte for byte with the raw file's.
# Prints a Markdown table and writes OUT_DIR/formats.json.
set -euo pipefail
BIN=${1:?usage: benches/formats.sh TETRALOD_BINARY OUT_DIR}
OUT=${2:?usage: benches/formats.sh TETRALOD_BINARY OUT_DIR}
N=${N:-512}
PY=${PYTHON:-python3}
mkdir -p "$OUT"
RAW="$OUT/mixing$N.raw"

echo "== mixing layer ${N}³ u8" >&2
"$BIN" synth mixing --dims "$N,$N,$N" -o "$RAW" >/dev/null 2>&1

echo "== conversions (tifffile, zarr-python, pydicom, MetaImage, VTK, NumPy, mrcfile)" >&2
rm -rf "$OUT/stack.tif" "$OUT/slices" "$OUT/ome.zarr" "$OUT/dicom" "$OUT/header.mhd" "$OUT/zlib.mha" \
  "$OUT/points.vtk" "$OUT/image.vti" "$OUT/array.npy" "$OUT/density.map.gz" "$OUT/mixing_u16.raw"
"$PY" - "$RAW" "$N" "$OUT" <<'PY'
import os, sys, zlib
import numpy as np
import mrcfile, numcodecs, tifffile, vtk, zarr
from vtk.util.numpy_support import numpy_to_vtk
from pydicom.dataset import Dataset, FileMetaDataset
from pydicom.uid import CTImageStorage, ExplicitVRLittleEndian, generate_uid

raw, n, out = sys.argv[1], int(sys.argv[2]), sys.argv[3]
v = np.fromfile(raw, dtype=np.uint8).reshape(n, n, n)  # z, y, x
head = f"ObjectType = Image\nNDims = 3\nDimSize = {n} {n} {n}\nElementType = MET_UCHAR\n"
with open(os.path.join(out, "header.mhd"), "w") as f:
    f.write(head + f"ElementDataFile = {os.path.basename(raw)}\n")
with open(os.path.join(out, "zlib.mha"), "wb") as f:
    f.write((head + "CompressedData = True\nElementDataFile = LOCAL\n").encode())
    f.write(zlib.compress(v.tobytes(), 6))
with open(os.path.join(out, "points.vtk"), "wb") as f:
    f.write(("# vtk DataFile Version 3.0\nmixing layer\nBINARY\nDATASET STRUCTURED_POINTS\n"
             f"DIMENSIONS {n} {n} {n}\nSPACING 1 1 1\nORIGIN 0 0 0\nPOINT_DATA {n**3}\n"
             "SCALARS mixing unsigned_char 1\nLOOKUP_TABLE default\n").encode())
    f.write(v.tobytes())
img = vtk.vtkImageData()
img.SetDimensions(n, n, n)
scalars = numpy_to_vtk(v.ravel(), deep=True)
scalars.SetName("mixing")
img.GetPointData().SetScalars(scalars)
w = vtk.vtkXMLImageDataWriter()
w.SetInputData(img)
w.SetFileName(os.path.join(out, "image.vti"))
w.SetDataModeToAppended()
w.SetEncodeAppendedData(False)
w.SetCompressorTypeToZLib()
w.SetHeaderTypeToUInt64()
w.Write()
del img, scalars
np.save(os.path.join(out, "array.npy"), v)
# MRC has no u8 mode: uint16 (mode 6), values as they are.
# Its store is compared with that of the same samples as a raw u16 file.
with mrcfile.new(os.path.join(out, "density.map.gz"), compression="gzip") as m:
    m.set_data(v.astype(np.uint16))
v.astype("<u2").tofile(os.path.join(out, "mixing_u16.raw"))
tifffile.imwrite(os.path.join(out, "stack.tif"), v, bigtiff=v.nbytes > 2**31)
os.makedirs(os.path.join(out, "slices"))
for z in range(n):
    tifffile.imwrite(os.path.join(out, "slices", f"slice_{z:04d}.tif"), v[z])
root = zarr.open_group(os.path.join(out, "ome.zarr"), mode="w")
a = root.create_dataset("0", shape=v.shape, chunks=(64, 64, 64), dtype="u1",
                        compressor=numcodecs.Zstd(level=3))
a[...] = v
root.attrs["multiscales"] = [{
    "version": "0.4",
    "axes": [{"name": c, "type": "space"} for c in "zyx"],
    "datasets": [{"path": "0", "coordinateTransformations": [
        {"type": "scale", "scale": [1.0, 1.0, 1.0]}]}],
}]
os.makedirs(os.path.join(out, "dicom"))
series, study = generate_uid(), generate_uid()
for z in range(n):
    meta = FileMetaDataset()
    meta.MediaStorageSOPClassUID = CTImageStorage
    meta.MediaStorageSOPInstanceUID = generate_uid()
    meta.TransferSyntaxUID = ExplicitVRLittleEndian
    ds = Dataset()
    ds.file_meta = meta
    ds.SOPClassUID = CTImageStorage
    ds.SOPInstanceUID = meta.MediaStorageSOPInstanceUID
    ds.Modality = "CT"
    ds.StudyInstanceUID, ds.SeriesInstanceUID = study, series
    ds.InstanceNumber = z + 1
    ds.ImagePositionPatient = [0.0, 0.0, float(z)]
    ds.ImageOrientationPatient = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0]
    ds.PixelSpacing = [1.0, 1.0]
    ds.SamplesPerPixel = 1
    ds.PhotometricInterpretation = "MONOCHROME2"
    ds.Rows = ds.Columns = n
    ds.BitsAllocated = ds.BitsStored = 8
    ds.HighBit = 7
    ds.PixelRepresentation = 0
    ds.PixelData = v[z].tobytes()
    ds["PixelData"].VR = "OB"
    ds.save_as(os.path.join(out, "dicom", f"IM{z:04d}.dcm"), enforce_file_format=True)
PY

# encode NAME ARGS...: streamed integer encode, whole process; prints
# "NAME wall_s peak_kib".
encode() {
  local name=$1
  shift
  /usr/bin/time -f '%e %M' -o "$OUT/$name.time" \
    "$BIN" encode "$@" -o "$OUT/$name.tlod" --streaming --integer >/dev/null 2>&1
  echo "$name $(cat "$OUT/$name.time")"
}

echo "== streamed encodes" >&2
{
  encode raw "$RAW" --dims "$N,$N,$N" --type u8
  encode metaimage "$OUT/header.mhd"
  encode metaimage_zlib "$OUT/zlib.mha"
  encode vtk "$OUT/points.vtk"
  encode vti "$OUT/image.vti"
  encode npy "$OUT/array.npy"
  encode raw_u16 "$OUT/mixing_u16.raw" --dims "$N,$N,$N" --type u16
  encode mrc "$OUT/density.map.gz"
  encode tiff "$OUT/stack.tif"
  encode tiff_slices "$OUT/slices"
  encode ome_zarr "$OUT/ome.zarr"
  encode dicom "$OUT/dicom"
} > "$OUT/times.txt"

"$PY" - "$OUT" "$N" <<'PY'
import filecmp, json, os, sys
out, n = sys.argv[1], int(sys.argv[2])
labels = {"raw": "raw file (`--dims --type u8`)", "tiff": "multi-page TIFF, uncompressed",
          "metaimage": "MetaImage header naming the raw file (`.mhd`)",
          "metaimage_zlib": "MetaImage, zlib (`.mha`)",
          "vtk": "legacy VTK, binary (`.vtk`)",
          "vti": "VTK XML image, appended raw, zlib (`.vti`)",
          "npy": "NumPy array (`.npy`)",
          "raw_u16": "the same samples as a raw u16 file",
          "mrc": "MRC map, uint16, gzipped (`.map.gz`; store against the raw u16 file's)",
          "tiff_slices": "folder of TIFF slices, uncompressed",
          "ome_zarr": "OME-Zarr 0.4 (Zarr v2, 64³ chunks, zstd)",
          "dicom": "DICOM series, explicit VR LE, 8-bit"}
rows = []
for line in open(os.path.join(out, "times.txt")):
    name, wall, kib = line.split()
    base = "raw_u16" if name == "mrc" else "raw"
    same = filecmp.cmp(os.path.join(out, base + ".tlod"), os.path.join(out, name + ".tlod"),
                       shallow=False)
    rows.append({"format": name, "wall_s": float(wall),
                 "mvoxel_per_s": n**3 / 1e6 / max(float(wall), 1e-9),
                 "peak_rss_mib": int(kib) / 1024, "store_identical": same})
json.dump({"dims": [n, n, n], "rows": rows}, open(os.path.join(out, "formats.json"), "w"),
          indent=1)
print(f"| {n}³ mixing layer, streamed `--integer` encode | wall s | Mvoxel/s | peak RSS MiB "
      "| store identical to the raw file's |")
print("|---|---|---|---|---|")
for r in rows:
    same = "—" if r["format"] in ("raw", "raw_u16") else ("yes" if r["store_identical"] else "**no**")
    print(f"| {labels[r['format']]} | {r['wall_s']:.2f} | {r['mvoxel_per_s']:.1f} "
          f"| {r['peak_rss_mib']:.0f} | {same} |")
PY
