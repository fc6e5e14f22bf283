#!/usr/bin/env python3
"""Writes the fuzz targets' seed corpus (small valid inputs) into
fuzz/corpus/TARGET/; the store seed needs a tetralod binary:
`python3 fuzz/seeds.py [path/to/tetralod]`."""
import gzip, json, os, struct, subprocess, sys, tempfile, zlib

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "corpus")


def put(target, name, data):
    d = os.path.join(ROOT, target)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, name), "wb") as f:
        f.write(data)


def nrrd():
    body = bytes(range(8))
    head = b"NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2 2 2\nspacings: 1 2 3\n"
    put("nrrd", "raw", b"\x00" + head + b"encoding: raw\n\n" + body)
    put("nrrd", "gzip", b"\x00" + head + b"encoding: gzip\n\n" + gzip.compress(body))
    put("nrrd", "ascii", b"\x00" + head + b"encoding: ascii\n\n" + b"0 1 2 3 4 5 6 7\n")
    hdr = head + b"encoding: raw\ndata file: d.raw\n"
    # Detached: header and data split at the middle of the rest.
    pad = body * ((len(hdr) + len(body) - 1) // len(body))
    put("nrrd", "detached", b"\x01" + hdr + pad[: len(hdr)])


def metaimage():
    body = bytes(range(8))
    head = (b"ObjectType = Image\nNDims = 3\nDimSize = 2 2 2\nElementType = MET_UCHAR\n"
            b"ElementSpacing = 1 2 3\nOffset = 0 0 0\n")
    put("metaimage", "raw", b"\x00" + head + b"ElementDataFile = LOCAL\n" + body)
    put("metaimage", "zlib", b"\x00" + head + b"CompressedData = True\nElementDataFile = LOCAL\n"
        + zlib.compress(body))
    hdr = head + b"ElementDataFile = d.raw\n"
    # Detached: header and data split at the middle of the rest.
    pad = body * ((len(hdr) + len(body) - 1) // len(body))
    put("metaimage", "detached", b"\x01" + hdr + pad[: len(hdr)])


def vtk():
    head = (b"# vtk DataFile Version 3.0\nseed\n%s\nDATASET STRUCTURED_POINTS\n"
            b"DIMENSIONS 2 2 2\nSPACING 1 2 3\nORIGIN 0 0 0\nPOINT_DATA 8\n")
    put("vtk", "binary", head % b"BINARY" + b"SCALARS v short 1\nLOOKUP_TABLE default\n"
        + struct.pack(">8h", *range(-4, 4)) + b"\nFIELD f 0\n")
    put("vtk", "ascii", head % b"ASCII" + b"SCALARS v double\nLOOKUP_TABLE default\n"
        + b"0 0.5 1 1.5 2 2.5 3 3.5\n")
    put("vtk", "colour", head % b"BINARY" + b"COLOR_SCALARS v 1\n" + bytes(range(8)))


def vti():
    import base64
    def image(array, attrs=b"", appended=b""):
        return (b'<?xml version="1.0"?>\n<VTKFile type="ImageData" version="1.0" '
                b'byte_order="LittleEndian" header_type="UInt32"' + attrs + b'>\n'
                b'<ImageData WholeExtent="0 1 0 1 0 1" Origin="0 0 0" Spacing="1 2 3">\n'
                b'<Piece Extent="0 1 0 1 0 1">\n<PointData Scalars="v">\n' + array +
                b'\n</PointData>\n<CellData>\n</CellData>\n</Piece>\n</ImageData>\n' +
                appended + b'</VTKFile>\n')
    body = struct.pack("<8h", *range(-4, 4))
    put("vti", "ascii", image(b'<DataArray type="Int16" Name="v" format="ascii">'
                              b'-4 -3 -2 -1 0 1 2 3</DataArray>'))
    packed = zlib.compress(body)
    header = struct.pack("<4I", 1, 32768, len(body), len(packed))
    put("vti", "binary_zlib", image(b'<DataArray type="Int16" Name="v" format="binary">' +
                                    base64.b64encode(header) + base64.b64encode(packed) +
                                    b'</DataArray>', b' compressor="vtkZLibDataCompressor"'))
    put("vti", "appended", image(b'<DataArray type="Int16" Name="v" format="appended" '
                                 b'offset="0"/>', appended=b'<AppendedData encoding="raw">\n _' +
                                 struct.pack("<I", len(body)) + body + b'\n</AppendedData>\n'))


def mrc():
    def map_file(mode, body, big=False, extended=b""):
        o = ">" if big else "<"
        h = bytearray(1024)
        struct.pack_into(o + "4i", h, 0, 2, 2, 2, mode)
        struct.pack_into(o + "3i3f", h, 28, 2, 2, 2, 3.0, 3.0, 3.0)
        struct.pack_into(o + "3i", h, 64, 1, 2, 3)
        struct.pack_into(o + "i", h, 92, len(extended))
        struct.pack_into(o + "3f", h, 196, 1.0, 2.0, 3.0)
        h[208:212] = b"MAP "
        h[212:214] = b"\x11\x11" if big else b"\x44\x44"
        return bytes(h) + extended + body
    put("mrc", "f32", map_file(2, struct.pack("<8f", *range(8))))
    put("mrc", "i16_big", map_file(1, struct.pack(">8h", *range(-4, 4)), True, b"x" * 16))
    put("mrc", "gzip", gzip.compress(map_file(0, bytes(range(8)))))


def pvti():
    # The pieces a.vti (x 0..1) and b.vti (x 1..3) the target writes beside it.
    head = (b'<?xml version="1.0"?>\n<VTKFile type="PImageData" version="0.1">\n'
            b'<PImageData WholeExtent="0 3 0 1 0 1" GhostLevel="1" Origin="0 0 0" '
            b'Spacing="1 1 1">\n<PPointData><PDataArray type="UInt16" Name="v"/></PPointData>\n')
    pieces = (b'<Piece Extent="0 1 0 1 0 1" Source="a.vti"/>\n'
              b'<Piece Extent="1 3 0 1 0 1" Source="b.vti"/>\n')
    put("pvti", "two", head + pieces + b"</PImageData>\n</VTKFile>\n")
    put("pvti", "one", head.replace(b"0 3 0 1", b"0 1 0 1") + pieces.split(b"\n")[0]
        + b"\n</PImageData>\n</VTKFile>\n")


def npy():
    def save(descr, shape, body, fortran=False, version=1):
        d = "{'descr': '%s', 'fortran_order': %s, 'shape': %s, }" % (descr, fortran, shape)
        pre = 10 if version == 1 else 12
        d += " " * (-(pre + len(d) + 1) % 64) + "\n"
        size = struct.pack("<H" if version == 1 else "<I", len(d))
        return b"\x93NUMPY" + bytes([version, 0]) + size + d.encode() + body
    put("npy", "u1", save("|u1", (2, 2, 2), bytes(range(8))))
    put("npy", "f8", save(">f8", (2, 2, 2), struct.pack(">8d", *range(8)), True, 2))
    put("npy", "i2", save("<i2", (1, 2, 2, 2), struct.pack("<8h", *range(-4, 4)), version=3))


def nifti(dims=(2, 2, 2), datatype=2, bitpix=8, data=bytes(range(8))):
    h = bytearray(352)
    struct.pack_into("<i", h, 0, 348)
    struct.pack_into("<8h", h, 40, 3, *dims, 1, 1, 1, 1)
    struct.pack_into("<hh", h, 70, datatype, bitpix)
    struct.pack_into("<4f", h, 76, 1.0, 1.0, 1.0, 1.0)
    struct.pack_into("<f", h, 108, 352.0)
    struct.pack_into("<f", h, 112, 1.0)
    h[344:348] = b"n+1\0"
    f = bytes(h) + data
    put("nifti", "plain", b"\x00" + f)
    put("nifti", "gzip", b"\x01" + gzip.compress(f))
    # NIfTI-2: a single file, and a pair (the header padded to 540 bytes).
    h2 = bytearray(544)
    struct.pack_into("<i8shh", h2, 0, 540, b"n+2\0\r\n\x1a\n", datatype, bitpix)
    struct.pack_into("<8q", h2, 16, 3, *dims, 1, 1, 1, 1)
    struct.pack_into("<8d", h2, 104, 1.0, 1.0, 2.0, 3.0, 1.0, 1.0, 1.0, 1.0)
    struct.pack_into("<qd", h2, 168, 544, 1.0)
    put("nifti", "two", b"\x00" + bytes(h2) + data)
    pair = bytearray(h2[:540])
    pair[4:12] = b"ni2\0\r\n\x1a\n"
    struct.pack_into("<q", pair, 168, 0)
    put("nifti", "pair", b"\x02" + bytes(pair) + data)


def tiff(pages=2, w=3, h=2):
    """A little-endian multi-page u8 TIFF, uncompressed."""
    out = bytearray(b"II*\x00\x00\x00\x00\x00")
    ifd_offsets = []
    for p in range(pages):
        data = bytes((p * 16 + i) % 256 for i in range(w * h))
        strip = len(out)
        out += data
        if len(out) % 2:
            out += b"\0"
        ifd_offsets.append(len(out))
        tags = [(256, 3, 1, w), (257, 3, 1, h), (258, 3, 1, 8), (259, 3, 1, 1),
                (262, 3, 1, 1), (273, 4, 1, strip), (277, 3, 1, 1),
                (278, 3, 1, h), (279, 4, 1, w * h)]
        out += struct.pack("<H", len(tags))
        for tag, ty, n, v in tags:
            out += struct.pack("<HHI", tag, ty, n) + (struct.pack("<HH", v, 0) if ty == 3 else struct.pack("<I", v))
        out += b"\0\0\0\0"  # next IFD, patched below
    struct.pack_into("<I", out, 4, ifd_offsets[0])
    for a, b in zip(ifd_offsets, ifd_offsets[1:]):
        n = struct.unpack_from("<H", out, a)[0]
        struct.pack_into("<I", out, a + 2 + 12 * n, b)
    put("tiff", "two-pages", bytes(out))


def element(group, elem, vr, value):
    if isinstance(value, str):
        value = value.encode()
        if len(value) % 2:
            value += b" "
    if vr in (b"OB", b"OW", b"SQ", b"UN", b"UT"):
        return struct.pack("<HH2sHI", group, elem, vr, 0, len(value)) + value
    return struct.pack("<HH2sH", group, elem, vr, len(value)) + value


def dicom(z=0.0, rows=2, cols=3):
    ds = dicom_elements(z, rows, cols)
    pixels = struct.pack(f"<{rows*cols}h", *range(rows * cols))
    f = dicom_file("1.2.840.10008.1.2.1", ds + element(0x7FE0, 0x0010, b"OW", pixels))
    put("dicom", "one-slice", b"\x00" + f)
    put("dicom", "two-slices", b"\x01" + f)
    # RLE Lossless: one fragment, two segments (high bytes, then low), each
    # a literal run; an empty basic offset table first.
    planes = [bytes(v >> 8 & 0xFF for v in range(rows * cols)),
              bytes(v & 0xFF for v in range(rows * cols))]
    segments = [bytes([len(p) - 1]) + p for p in planes]
    header = struct.pack("<16I", 2, 64, 64 + len(segments[0]), *[0] * 13)
    frame = header + b"".join(segments)
    frame += b"\0" * (len(frame) % 2)
    item = lambda b: struct.pack("<HHI", 0xFFFE, 0xE000, len(b)) + b
    encapsulated = (struct.pack("<HH2sHI", 0x7FE0, 0x0010, b"OB", 0, 0xFFFFFFFF) + item(b"") + item(frame)
                    + struct.pack("<HHI", 0xFFFE, 0xE0DD, 0))
    put("dicom", "rle", b"\x00" + dicom_file("1.2.840.10008.1.2.5", ds + encapsulated))
    # Deflated Explicit VR Little Endian: the data set after the meta group
    # as raw deflate.
    d = zlib.compressobj(9, zlib.DEFLATED, -15)
    deflated = d.compress(ds + element(0x7FE0, 0x0010, b"OW", pixels)) + d.flush()
    put("dicom", "deflated", b"\x00" + dicom_file("1.2.840.10008.1.2.1.99", deflated))


def dicom_file(ts, dataset):
    """Preamble, DICM, the file meta group naming transfer syntax `ts`,
    then `dataset` as given."""
    meta = element(0x0002, 0x0010, b"UI", ts + "\0")
    meta = element(0x0002, 0x0000, b"UL", struct.pack("<I", len(meta))) + meta
    return b"\0" * 128 + b"DICM" + meta + dataset


def dicom_elements(z, rows, cols):
    """The elements of a CT slice up to its pixel data."""
    return b"".join([
        element(0x0008, 0x0060, b"CS", "CT"),
        element(0x0018, 0x0050, b"DS", "1"),
        element(0x0020, 0x000E, b"UI", "1.2.3.4\0"),
        element(0x0020, 0x0013, b"IS", "1"),
        element(0x0020, 0x0032, b"DS", f"0\\0\\{z}"),
        element(0x0020, 0x0037, b"DS", "1\\0\\0\\0\\1\\0"),
        element(0x0028, 0x0002, b"US", struct.pack("<H", 1)),
        element(0x0028, 0x0004, b"CS", "MONOCHROME2"),
        element(0x0028, 0x0010, b"US", struct.pack("<H", rows)),
        element(0x0028, 0x0011, b"US", struct.pack("<H", cols)),
        element(0x0028, 0x0030, b"DS", "0.5\\0.5"),
        element(0x0028, 0x0100, b"US", struct.pack("<H", 16)),
        element(0x0028, 0x0101, b"US", struct.pack("<H", 12)),
        element(0x0028, 0x0102, b"US", struct.pack("<H", 11)),
        element(0x0028, 0x0103, b"US", struct.pack("<H", 1)),
        element(0x0028, 0x1052, b"DS", "-1024"),
        element(0x0028, 0x1053, b"DS", "1"),
    ])


def zarr():
    v2 = json.dumps({"zarr_format": 2, "shape": [2, 3, 4], "chunks": [2, 3, 4],
                     "dtype": "<u2", "compressor": None, "fill_value": 0,
                     "order": "C", "filters": None}).encode()
    put("zarr", "v2", struct.pack("<H", len(v2)) + v2 + struct.pack("<24H", *range(24)))
    v3 = json.dumps({"zarr_format": 3, "node_type": "array", "shape": [2, 3, 4],
                     "data_type": "uint8", "chunk_grid": {"name": "regular", "configuration": {"chunk_shape": [2, 3, 4]}},
                     "chunk_key_encoding": {"name": "default"}, "fill_value": 0,
                     "codecs": [{"name": "bytes", "configuration": {"endian": "little"}}]}).encode()
    put("zarr", "v3", struct.pack("<H", len(v3) | 0x8000) + v3 + bytes(range(24)))
    # One shard of 2x1x2 inner chunks of 1x3x2 uint16, index at the end
    # with its CRC-32C.
    sharded = json.dumps({"zarr_format": 3, "node_type": "array", "shape": [2, 3, 4],
                          "data_type": "uint16", "chunk_grid": {"name": "regular", "configuration": {"chunk_shape": [2, 3, 4]}},
                          "chunk_key_encoding": {"name": "default"}, "fill_value": 0,
                          "codecs": [{"name": "sharding_indexed", "configuration": {
                              "chunk_shape": [1, 3, 2],
                              "codecs": [{"name": "bytes", "configuration": {"endian": "little"}}],
                              "index_codecs": [{"name": "bytes", "configuration": {"endian": "little"}},
                                               {"name": "crc32c"}]}}]}).encode()
    body = struct.pack("<24H", *range(24))
    index = b"".join(struct.pack("<QQ", 12 * i, 12) for i in range(4))
    shard = body + index + struct.pack("<I", crc32c(index))
    put("zarr", "v3-sharded", struct.pack("<H", len(sharded) | 0x8000) + sharded + shard)


def crc32c(data):
    """CRC-32C (Castagnoli), bit by bit."""
    crc = 0xFFFFFFFF
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = (crc >> 1) ^ 0x82F63B78 if crc & 1 else crc >> 1
    return crc ^ 0xFFFFFFFF


def small():
    cam = {"eye": [10, -30, 20], "target": [8, 8, 8], "up": [0, 0, 1], "fovy_deg": 45, "width": 64, "height": 48}
    put("camera_json", "camera", json.dumps(cam).encode())
    path = {"keyframes": [{"time": 0, "eye": [16, -60, 20], "target": [16, 16, 16], "up": [0, 0, 1]},
                          {"time": 1, "eye": [70, 16, 30], "target": [16, 16, 16], "up": [0, 0, 1], "fovy_deg": 30}]}
    put("flight_path", "path", b"\x09" + json.dumps(path).encode())
    script = [{"drag": [40, -10]}, {"zoom": 3}, {"mode": "fly"}, {"fly": [1.5, 0, -2]},
              {"iso": 80}, {"tau": 2}, {"wireframe": True}, {"frames": 2}, {"settle": True}]
    put("viewer_script", "script", json.dumps(script).encode())
    ply = b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"
    put("ply", "triangle", ply)
    put("raw", "u8", bytes([2, 2, 2, 0]) + bytes(range(8)))


def store(binary):
    with tempfile.TemporaryDirectory() as d:
        raw = os.path.join(d, "v.raw")
        with open(raw, "wb") as f:
            f.write(bytes((x * y + z) % 256 for z in range(9) for y in range(9) for x in range(9)))
        u8 = [raw, "--dims", "9,9,9", "--type", "u8"]
        for name, extra in [("f32", []), ("integer", ["--integer"]), ("raw-chunks", ["--raw-chunks"])]:
            out = os.path.join(d, name + ".tlod")
            subprocess.run([binary, "encode", *u8, "-o", out, "--json", *extra],
                           check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            put("store", name, open(out, "rb").read())
        out = os.path.join(d, "m.ply")
        subprocess.run([binary, "extract", "--synthetic", "sphere:9", "--iso", "0", "-o", out],
                       check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        put("ply", "binary", open(out, "rb").read())


nrrd(); metaimage(); vtk(); vti(); pvti(); npy(); mrc(); nifti(); tiff(); dicom(); zarr(); small()
if len(sys.argv) > 1:
    store(sys.argv[1])
