#!/usr/bin/env python3
"""Writes the small synthetic fuzz seeds under formats/fuzz/corpus/<parser>/.

Standard library only. Run from anywhere: python3 formats/fuzz/make_seeds.py
corpus/exr/small.exr is not written here: it was produced once by
panconvert::EncodeExr (a 4x3 image with one half and one float channel).
Likewise corpus/cvo_legacy/* were written once by SerializeLegacyNdarray /
SerializeLegacyIntList / SerializeLegacyStringList (formats/pyarrow_legacy_writer.h; a 2x3x3
uint8 and a 2x2x2 float32 array, [0, 1, 2, 1000000], three keys), and
corpus/pickle/numpy_*.pkl were written once by pickle.dumps (Python 3.11, numpy 1.24.2) of
the dict in formats/pickle_test.cc (protocols 3, 4, 5) and of a big-endian Fortran-order
int16 array (protocol 4); the numpy-free pickle seeds are written here. corpus/npz/*.npz
are np.savez / np.savez_compressed (numpy 1.24.2) of the arrays in formats/npz_test.cc.
corpus/fuzz/corpus/recipe/panmatch.json and synthetic-mini.json (beside the recipe
harness) are copies of manifests/.
The files with 40-hex-digit names are fuzzer-generated inputs kept by the
minimised long runs (docs/fuzzing.md), from these seeds only.
The seeds are tiny valid files of each format (plus a few edge cases); they
are committed so the fuzz smoke run works without ../shared/realdata.
"""
import os
import pickle
import struct
import zlib

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.join(HERE, "corpus")
# Harnesses that live beside their parser elsewhere keep their seeds there.
ROOTS = {"recipe": os.path.join(HERE, "..", "..", "corpus", "fuzz", "corpus")}


def crc32c(data):
    crc = 0xFFFFFFFF
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = (crc >> 1) ^ (0x82F63B78 if crc & 1 else 0)
    return crc ^ 0xFFFFFFFF


def masked_crc32c(data):
    crc = crc32c(data)
    return (((crc >> 15) | (crc << 17)) + 0xA282EAD8) & 0xFFFFFFFF


def tfrecord(records):
    out = b""
    for data in records:
        length = struct.pack("<Q", len(data))
        out += length + struct.pack("<I", masked_crc32c(length)) + data
        out += struct.pack("<I", masked_crc32c(data))
    return out


def varint(value):
    out = b""
    while value >= 0x80:
        out += bytes([(value & 0x7F) | 0x80])
        value >>= 7
    return out + bytes([value])


def pb_field(number, payload):
    return varint(number << 3 | 2) + varint(len(payload)) + payload


def tf_example(features):
    """features: {name: ("bytes", [b..]) | ("float", [f..]) | ("int64", [i..])}"""
    body = b""
    for name, (kind, values) in features.items():
        if kind == "bytes":
            lst, field = b"".join(pb_field(1, v) for v in values), 1
        elif kind == "float":
            lst, field = pb_field(1, b"".join(struct.pack("<f", v) for v in values)), 2
        else:
            lst, field = pb_field(1, b"".join(varint(v & (2**64 - 1)) for v in values)), 3
        entry = pb_field(1, name.encode()) + pb_field(2, pb_field(field, lst))
        body += pb_field(1, entry)
    return pb_field(1, body)


def put(parser, name, data):
    folder = os.path.join(ROOTS.get(parser, ROOT), parser)
    os.makedirs(folder, exist_ok=True)
    if isinstance(data, str):
        data = data.encode()
    with open(os.path.join(folder, name), "wb") as f:
        f.write(data)


def png(width, height, bit_depth, colour_type, rows):
    def chunk(kind, payload):
        body = kind + payload
        return struct.pack(">I", len(payload)) + body + struct.pack(">I", zlib.crc32(body))
    raw = b"".join(b"\x00" + row for row in rows)
    return (b"\x89PNG\r\n\x1a\n" +
            chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, bit_depth, colour_type, 0, 0, 0)) +
            chunk(b"IDAT", zlib.compress(raw, 9)) + chunk(b"IEND", b""))


def main():
    tag = struct.pack("<f", 202021.25)
    put("flo", "2x2.flo", tag + struct.pack("<ii", 2, 2) +
        struct.pack("<8f", 1.5, -2.0, 0.0, 0.25, 1e10, 1e10, -3.0, 4.0))
    put("flo", "1x1_nan.flo", tag + struct.pack("<ii", 1, 1) + struct.pack("<I", 0x7fc00000) * 2)
    put("sintel", "2x1.dpt", tag + struct.pack("<ii", 2, 1) + struct.pack("<2f", 1.0, 2.5))
    put("sintel", "identity.cam", tag + struct.pack("<21d", *([1, 0, 0, 0, 1, 0, 0, 0, 1] +
                                                        [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0])))
    plain = {"pair_infos": [((1, 2), 0.25, None)], "b": b"\x00x", "s": "\u00e9", "t": True}
    put("pickle", "plain_p4.pkl", pickle.dumps(plain, protocol=4))
    put("pickle", "plain_p2.pkl", pickle.dumps([1, -70000, 2 ** 40, 1.5, "a"], protocol=2))
    put("pfm", "gray_le.pfm", b"Pf\n2 2\n-1.0\n" + struct.pack("<4f", 1, 2, 3, float("inf")))
    put("pfm", "color_be.pfm", b"PF\n1 2\n1.0\n" + struct.pack(">6f", 1, 2, 0, 3, 4, 0))

    def npy(descr, shape, payload, fortran=False, version=1):
        header = "{'descr': '%s', 'fortran_order': %s, 'shape': %s, }" % (
            descr, "True" if fortran else "False", shape)
        length_size = 2 if version == 1 else 4
        pad = (64 - (6 + 2 + length_size + len(header) + 1) % 64) % 64
        header = header + " " * pad + "\n"
        size = struct.pack("<H" if version == 1 else "<I", len(header))
        return b"\x93NUMPY" + bytes([version, 0]) + size + header.encode() + payload
    put("npy", "f4_2x2x2.npy", npy("<f4", "(2, 2, 2)", struct.pack("<8f", *range(8))))
    put("npy", "u1_2x3.npy", npy("|u1", "(2, 3)", bytes(range(6))))
    put("npy", "i2_be_fortran.npy", npy(">i2", "(2, 2)", struct.pack(">4h", 1, -2, 3, -4), True, 2))
    put("npy", "f2_v3.npy", npy("<f2", "(3,)", struct.pack("<3H", 0x3c00, 0x7e00, 0x0001), False, 3))

    gray16 = [struct.pack(">2H", 0, 5000), struct.pack(">2H", 256, 65535)]
    rgb16 = [struct.pack(">6H", 32768 + 64, 32768 - 32, 1, 32768, 32768, 0)]
    put("png16", "gray16.png", png(2, 2, 16, 0, gray16))
    put("png16", "rgb16.png", png(2, 1, 16, 2, rgb16))
    put("image", "gray8.png", png(2, 2, 8, 0, [b"\x00\xff", b"\x10\x20"]))
    put("image", "rgba8.png", png(1, 1, 8, 6, [b"\x01\x02\x03\x04"]))
    put("image", "rgb16.png", png(2, 1, 16, 2, rgb16))
    put("image", "2x2.ppm", b"P6\n# seed\n2 2\n255\n" + bytes(range(12)))
    put("image", "2x1.pgm", b"P5 2 1 65535\n" + struct.pack(">2H", 1, 65535))
    # A minimal baseline JPEG would need a real encoder; SOI..EOI structure only:
    put("image", "markers.jpg", b"\xff\xd8\xff\xe0\x00\x04ab\xff\xd9")

    put("camera_text", "synthetic_calib.txt",
        "cam0=[100 0 50; 0 100 40; 0 0 1]\ncam1=[100 0 60; 0 100 40; 0 0 1]\n"
        "doffs=10\nbaseline=120.5\nwidth=100\nheight=80\nndisp=64\n")
    put("camera_text", "synthetic_pose_left.txt", "1 2 3 0 0 0 1\n-1.5e+00 2 3 0.5 0.5 0.5 0.5\n")
    put("camera_text", "intrinsic.txt",
        "frame cameraID K[0,0] K[1,1] K[0,2] K[1,2]\n0 0 725.0087 725.0087 620.5 187\n")
    put("camera_text", "extrinsic.txt",
        "frame cameraID r1,1 r1,2 r1,3 t1 r2,1 r2,2 r2,3 t2 r3,1 r3,2 r3,3 t3 0 0 0 1\n"
        "0 0 1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1\n")
    put("camera_text", "spring_intrinsics.txt",
        "1.4e+03 1.4e+03 960 540\n1402.5 1402.5 960 540\n")
    put("camera_text", "kitti_calib_cam_to_cam.txt",
        "calib_time: 09-Jan-2012 13:57:47\ncorner_dist: 9.950000e-02\n"
        "P_rect_02: 7.215377e+02 0.000000e+00 6.095593e+02 4.485728e+01 0.000000e+00 "
        "7.215377e+02 1.728540e+02 2.163791e-01 0.000000e+00 0.000000e+00 1.000000e+00 "
        "2.745884e-03\n")
    cols = ["scene_name", "settings_output_img_height", "settings_output_img_width",
            "settings_units_info_meters_scale"]
    cols += ["M_cam_from_uv_%d%d" % (i, j) for i in range(3) for j in range(3)]
    cols += ["M_proj_%d%d" % (i, j) for i in range(4) for j in range(4)]
    values = ["ai_001_001", "768.0", "1024.0", "0.0254"] + ["0.5", "0", "0", "0", "0.4", "0",
                                                             "-0.0", "0", "-1"] + ["1"] * 16
    put("hypersim_csv", "cameras.csv", ",".join(cols) + "\n" + ",".join(values) + "\n")
    put("hypersim_csv", "metadata_scene.csv",
        "parameter_name,parameter_value\nmeters_per_asset_unit,0.0254\n")
    put("hypersim_csv", "quoted.csv", 'a,b\n"x, ""y""",2\n')
    put("json_metadata", "_camera_settings.json",
        '{"camera_settings": [{"name": "L", "intrinsic_settings": {"fx": 768.2, "fy": 768.2, '
        '"cx": 480, "cy": 270}, "captured_image_size": {"width": 960, "height": 540}}]}')
    put("json_metadata", "data_ranges.json",
        '{"forward_flow": {"min": -2.5, "max": 3.0}, "backward_flow": {"min": -1, "max": 1}}')
    cams = struct.pack("<Q", 1) + struct.pack("<IiQQ", 1, 1, 640, 480) + struct.pack("<4d", 500, 500, 320, 240)
    put("colmap_model", "cameras.bin", cams)
    img = (struct.pack("<Q", 1) + struct.pack("<I", 3) + struct.pack("<7d", 1, 0, 0, 0, 0.5, 0, 1) +
           struct.pack("<I", 1) + b"a.jpg\x00" + struct.pack("<Q", 1) + struct.pack("<2dQ", 10.5, 3.0, 9))
    put("colmap_model", "images.bin", img)
    pts = (struct.pack("<Q", 1) + struct.pack("<Q", 9) + struct.pack("<3d", 1, 2, 3) + bytes([1, 2, 3]) +
           struct.pack("<d", 0.5) + struct.pack("<Q", 1) + struct.pack("<II", 3, 0))
    put("colmap_model", "points3D.bin", pts)
    put("colmap_model", "cameras.txt", "# c\n1 PINHOLE 640 480 500 500 320 240\n2 SIMPLE_RADIAL 64 48 50 32 24 0.01\n")
    put("colmap_model", "images.txt", "# i\n3 1 0 0 0 0.5 0 1 1 a.jpg\n10.5 3 9 1 2 -1\n4 1 0 0 0 0 0 0 2 b.jpg\n\n")
    put("colmap_model", "points3D.txt", "# p\n9 1 2 3 1 2 3 0.5 3 0 4 1\n")
    # HDF5 seeds need libhdf5 to write; the smoke run adds the real Hypersim
    # files when ../shared/realdata exists. A signature-only seed keeps the
    # folder non-empty.
    put("hdf5", "signature_only.h5", b"\x89HDF\r\n\x1a\n" + b"\x00" * 56)

    # Tar shards (DESIGN.md section 3): one npy-codec sample and one
    # kitti16-codec sample, 2x2 pixels, written as the shard writer does.
    def tar_member(name, data):
        header = bytearray(512)
        header[0:len(name)] = name.encode()
        header[100:108] = b"0000644\x00"
        header[108:116] = b"0000000\x00"
        header[116:124] = b"0000000\x00"
        header[124:136] = b"%011o\x00" % len(data)
        header[136:148] = b"00000000000\x00"
        header[148:156] = b" " * 8
        header[156:157] = b"0"
        header[257:265] = b"ustar\x0000"
        header[329:337] = b"0000000\x00"
        header[337:345] = b"0000000\x00"
        header[148:156] = b"%06o\x00 " % sum(header)
        return bytes(header) + data + b"\x00" * ((512 - len(data) % 512) % 512)

    def tar(members):
        return b"".join(tar_member(n, d) for n, d in members) + b"\x00" * 1024
    rgb = png(2, 2, 8, 2, [bytes(range(6)), bytes(range(6, 12))])
    valid = png(2, 2, 8, 0, [b"\xff\x00", b"\xff\xff"])
    flow = npy("<f4", "(2, 2, 2)", struct.pack("<8f", 0.5, -1, 0, 0, 2, 3, -4.25, 1))
    meta = b'{"dataset": "synthetic", "key": "k0", "task": "flow"}'
    put("tar", "npy_sample.tar", tar([("k0.img0.png", rgb), ("k0.img1.png", rgb),
                                      ("k0.flow.npy", flow), ("k0.valid.png", valid),
                                      ("k0.json", meta)]))
    kitti = png(2, 1, 16, 2, rgb16)
    put("tar", "kitti16_sample.tar", tar([("k1.img0.png", rgb), ("k1.img1.png", rgb),
                                          ("k1.flow.png", kitti), ("k1.json", b"{}")]))
    put("tar", "empty.tar", b"\x00" * 1024)

    # Dynamic Replica frame annotations (the JSON text; the harness gzips it):
    # two left frames of one sequence as the synth generator writes them.
    import json
    records = []
    for f in range(2):
        d = "seq_0-left"
        frame = "%04d" % f
        records.append({
            "sequence_name": "seq_0", "frame_number": f, "frame_timestamp": f / 30.0,
            "image": {"path": d + "/images/" + d + "-" + frame + ".png", "size": [360, 640]},
            "depth": {"path": d + "/depths/" + d + "-" + frame + ".geometric.png",
                      "scale_adjustment": 1.0, "mask_path": None},
            "mask": {"path": d + "/masks/" + d + "-" + frame + ".png", "mass": 0.0},
            "viewpoint": {"R": [[-1, 0, 0], [0, -1, 0], [0, 0, 1]], "T": [0.1 * f, 0, 2.0],
                          "focal_length": [1.5, 1.5], "principal_point": [-0.0027, -0.0027],
                          "intrinsics_format": "ndc_isotropic"},
            "meta": None, "camera_name": "left", "instance_id_map_path": None,
            "flow_forward": {"path": d + "/flow_forward/" + d + "_" + frame + ".png"} if f == 0 else None,
            "flow_forward_mask": None, "flow_backward": None, "flow_backward_mask": None,
            "trajectories": None})
    put("dynamic_replica", "two_frames.json", json.dumps(records))
    put("dynamic_replica", "empty_list.json", "[]")

    # Recipes: the shipped ones are added by hand (copies of manifests/*.json);
    # a minimal one here.
    put("recipe", "minimal.json", json.dumps({
        "recipe_version": 1, "name": "t", "stages": ["stage2"],
        "augmentation": {"stereo": {"crop": [64, 96], "dy_min": -4, "dy_max": 4,
                                    "rotation_k": [1, 3]}},
        "datasets": [{"name": "tartanair", "root": "${DATA}/tartanair",
                      "tasks": ["flow", "stereo"], "split": "Easy", "stages": ["stage2"],
                      "augmentation": "stereo", "target_samples": 10, "weight": 2.5},
                     {"name": "flyingchairs", "root": "/x$$y", "limit": 3}]}))

    # TFRecord framing and tf.train.Example (Kubric's TFDS form).
    example = tf_example({"video": ("bytes", [b"\x89PNG", b""]),
                          "metadata/forward_flow_range": ("float", [-1.5, 2.0]),
                          "forward_flow": ("int64", [0, 65535, 300, -1])})
    put("tf_example", "small.pb", example)
    put("tf_example", "empty.pb", b"")
    put("tfrecord", "two_records.tfrecord", tfrecord([example, b""]))
    put("tfrecord", "empty.tfrecord", b"")
    archive_seeds()


def archive_seeds():
    """Dataset archives (archive harness): byte 0 picks zip (even) or tar (odd)."""
    import io
    import tarfile
    import zipfile

    def zipped(compression):
        out = io.BytesIO()
        with zipfile.ZipFile(out, "w", compression) as z:
            z.writestr(zipfile.ZipInfo("top/", (1980, 1, 1, 0, 0, 0)), b"")
            for name, data in [("top/a.txt", b"hello" * 50), ("top/sub/b.bin", bytes(range(256)))]:
                info = zipfile.ZipInfo(name, (1980, 1, 1, 0, 0, 0))
                info.compress_type = compression
                info.external_attr = 0o100644 << 16
                z.writestr(info, data)
        return out.getvalue()
    put("archive", "stored.zip", b"\x00" + zipped(zipfile.ZIP_STORED))
    put("archive", "deflated.zip", b"\x00" + zipped(zipfile.ZIP_DEFLATED))

    def tarred(format):
        out = io.BytesIO()
        with tarfile.open(fileobj=out, mode="w", format=format) as t:
            folder = tarfile.TarInfo("./top")
            folder.type = tarfile.DIRTYPE
            t.addfile(folder)
            for name, data in [("./top/a.txt", b"hello"), ("top/" + "n" * 120 + ".txt", b"long")]:
                info = tarfile.TarInfo(name)
                info.size = len(data)
                t.addfile(info, io.BytesIO(data))
        return out.getvalue()
    put("archive", "gnu.tar", b"\x01" + tarred(tarfile.GNU_FORMAT))
    put("archive", "pax.tar", b"\x01" + tarred(tarfile.PAX_FORMAT))


if __name__ == "__main__":
    main()
