#!/usr/bin/env python3
"""Writes the hostile-input corpus under tests/corpus/<reader>/: every file must be refused with an
error (never a panic, an abort, a hang or unbounded memory) by the reader its folder names
(crates/cli/tests/hostile.rs). Fuzzer finds are added beside these by hand (cargo fuzz, docs/inputs.md).
Run: python3 scripts/make_corpus.py (deterministic; the files are committed)."""
import pathlib, struct, zlib

root = pathlib.Path(__file__).resolve().parent.parent / "tests" / "corpus"

def put(kind, name, data):
    d = root / kind
    d.mkdir(parents=True, exist_ok=True)
    (d / name).write_bytes(data if isinstance(data, bytes) else data.encode())

# --- clouds (PLY, PCD, NPY): mmgrasp_sensor::cloud::parse_cloud + validated
ply_head = "ply\nformat binary_little_endian 1.0\nelement vertex {n}\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
put("cloud", "ply_truncated_body.ply", ply_head.format(n=100).encode() + struct.pack("<3f", 0, 0, 0.5) * 3)
put("cloud", "ply_claims_10M_vertices.ply", ply_head.format(n=10_000_000).encode() + b"\0" * 64)
put("cloud", "ply_claims_2e19_vertices.ply", ply_head.format(n=18446744073709551615).encode())
put("cloud", "ply_negative_count.ply", ply_head.format(n=-5).encode())
put("cloud", "ply_no_end_header.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n")
put("cloud", "ply_no_vertex_element.ply", "ply\nformat ascii 1.0\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n")
put("cloud", "ply_missing_z.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n0 0\n")
put("cloud", "ply_letters_in_ascii.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 zero 0.5\n")
put("cloud", "ply_unknown_format.ply", "ply\nformat binary_middle_endian 1.0\nelement vertex 1\nproperty float x\nend_header\n")
put("cloud", "ply_huge_list.ply", "ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty list uint float x\nproperty float y\nproperty float z\nend_header\n".encode() + struct.pack("<I", 0xFFFFFFF0))
put("cloud", "ply_nan_point.ply", ply_head.format(n=2).encode() + struct.pack("<6f", 0, 0, 0.5, float("nan"), 0, 0.5))
put("cloud", "ply_inf_point.ply", ply_head.format(n=1).encode() + struct.pack("<3f", float("inf"), 0, 0.5))
put("cloud", "ply_zero_points.ply", ply_head.format(n=0))
put("cloud", "ply_magic_only.ply", "ply")

pcd_head = "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {d}\n"
put("cloud", "pcd_no_data_line.pcd", "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\n")
put("cloud", "pcd_binary_truncated.pcd", pcd_head.format(n=1000, d="binary").encode() + b"\0" * 100)
put("cloud", "pcd_claims_10M_points.pcd", pcd_head.format(n=10_000_000, d="binary").encode())
put("cloud", "pcd_points_overflow.pcd", pcd_head.format(n=2**70, d="binary").encode())
put("cloud", "pcd_fields_size_mismatch.pcd", "VERSION 0.7\nFIELDS x y z\nSIZE 4 4\nTYPE F F F\nPOINTS 1\nDATA ascii\n0 0 1\n")
put("cloud", "pcd_count_zero.pcd", "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 0 1\nPOINTS 1\nDATA ascii\n0 0 1\n")
put("cloud", "pcd_bad_type.pcd", "VERSION 0.7\nFIELDS x y z\nSIZE 3 4 4\nTYPE F F F\nPOINTS 1\nDATA ascii\n0 0 1\n")
put("cloud", "pcd_no_xyz.pcd", "VERSION 0.7\nFIELDS a b c\nSIZE 4 4 4\nTYPE F F F\nPOINTS 1\nDATA ascii\n0 0 1\n")
put("cloud", "pcd_ascii_short_line.pcd", pcd_head.format(n=2, d="ascii") + "0 0 1\n0 0\n")
put("cloud", "pcd_ascii_too_many_lines.pcd", pcd_head.format(n=1, d="ascii") + "0 0 1\n0 0 1\n")
put("cloud", "pcd_ascii_nan.pcd", pcd_head.format(n=2, d="ascii") + "nan nan nan\nnan 0 1\n")
put("cloud", "pcd_width_height_disagree.pcd", pcd_head.format(n=4, d="ascii").replace("WIDTH 4", "WIDTH 3"))
put("cloud", "pcd_compressed_lies.pcd", pcd_head.format(n=10, d="binary_compressed").encode() + struct.pack("<II", 1 << 30, 120) + b"\x05abc")
put("cloud", "pcd_compressed_bad_backref.pcd", pcd_head.format(n=1, d="binary_compressed").encode() + struct.pack("<II", 2, 12) + b"\xe0\xff")
put("cloud", "pcd_unknown_data.pcd", pcd_head.format(n=1, d="zstd"))
put("cloud", "pcd_unknown_header_line.pcd", "VERSION 0.7\nCOLOUR red\nFIELDS x y z\n")

def npy(descr, shape, body, version=b"\x01\x00"):
    h = "{'descr': '%s', 'fortran_order': False, 'shape': %s, }" % (descr, shape)
    while (len(h) + 11) % 64:
        h += " "
    h += "\n"
    return b"\x93NUMPY" + version + struct.pack("<H", len(h)) + h.encode() + body

put("cloud", "npy_truncated.npy", npy("<f4", "(100, 3)", b"\0" * 40))
put("cloud", "npy_claims_1e12_rows.npy", npy("<f8", "(1000000000000, 3)", b"\0" * 24))
put("cloud", "npy_shape_overflow.npy", npy("<f8", "(4294967296, 4294967296, 3)", b""))
put("cloud", "npy_int_dtype.npy", npy("<i4", "(1, 3)", b"\0" * 12))
put("cloud", "npy_object_dtype.npy", npy("|O", "(1, 3)", b"\0" * 24))
put("cloud", "npy_wrong_shape.npy", npy("<f4", "(5, 4)", b"\0" * 80))
put("cloud", "npy_one_dim.npy", npy("<f4", "(3,)", b"\0" * 12))
put("cloud", "npy_zero_points.npy", npy("<f4", "(0, 3)", b""))
put("cloud", "npy_nan.npy", npy("<f4", "(1, 3)", struct.pack("<3f", float("nan"), 0, 1)))
put("cloud", "npy_header_garbage.npy", b"\x93NUMPY\x01\x00\x10\x00{'descr': <<<<\n")
put("cloud", "npy_header_len_past_end.npy", b"\x93NUMPY\x01\x00\xff\xff{'descr'")
put("cloud", "npy_version_9.npy", npy("<f4", "(1, 3)", b"\0" * 12, version=b"\x09\x00"))
put("cloud", "not_a_cloud.bin", b"\x00\x01\x02garbage")
put("cloud", "empty_file", b"")

# --- PNG (depth, rgb, mask): mmgrasp_data::image::parse_depth / parse_rgb / parse_label
def chunk(kind, data):
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

def png(w, h, bit_depth, colour, raw, crc_ok=True):
    ihdr = chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, bit_depth, colour, 0, 0, 0))
    idat = chunk(b"IDAT", zlib.compress(raw))
    if not crc_ok:
        idat = idat[:-4] + b"\0\0\0\0"
    return b"\x89PNG\r\n\x1a\n" + ihdr + idat + chunk(b"IEND", b"")

good_depth = png(4, 2, 16, 0, b"".join(b"\0" + b"\x02\x58" * 4 for _ in range(2)))
put("png", "truncated.png", good_depth[: len(good_depth) // 2])
put("png", "ihdr_100000x100000.png", png(100000, 100000, 16, 0, b"\0" * 64))
put("png", "ihdr_zero_width.png", png(0, 2, 16, 0, b"\0"))
put("png", "bad_crc.png", png(4, 2, 16, 0, b"\0" * 18, crc_ok=False))
put("png", "idat_short.png", png(64, 64, 16, 0, b"\0" * 10))
put("png", "bad_bit_depth.png", png(4, 2, 7, 0, b"\0" * 18))
put("png", "bad_colour_type.png", png(4, 2, 8, 5, b"\0" * 18))
put("png", "magic_only.png", b"\x89PNG\r\n\x1a\n")
put("png", "not_png.png", b"GIF89a")
put("png", "zlib_bomb_header.png", b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", 8000, 8000, 16, 0, 0, 0, 0)) + chunk(b"IDAT", zlib.compress(b"\0" * (1 << 20))) + chunk(b"IEND", b""))

# --- SDF text: mmgrasp_geometry::Sdf::parse_text
put("sdf", "dims_overflow.sdf", "18446744073709551615 18446744073709551615 2\n0 0 0\n0.001\n1\n")
put("sdf", "dims_lie.sdf", "1000 1000 1000\n0 0 0\n0.001\n0.5\n")
put("sdf", "two_dims.sdf", "10 10\n0 0 0\n0.001\n")
put("sdf", "bad_value.sdf", "1 1 2\n0 0 0\n0.001\n0.5\nhalf\n")
put("sdf", "nan_resolution.sdf", "1 1 1\n0 0 0\nnan\n0.5\n")
put("sdf", "zero_resolution.sdf", "1 1 1\n0 0 0\n0\n0.5\n")
put("sdf", "empty.sdf", "")
put("sdf", "negative_dims.sdf", "-1 2 2\n0 0 0\n0.1\n")

# --- annotation XML: mmgrasp_data::annotation::parse_annotation
put("xml", "unclosed.xml", "<scene><obj><obj_id>3</obj_id><pos_in_world>0 0 0")
put("xml", "bad_numbers.xml", "<scene><obj><obj_id>3</obj_id><pos_in_world>0 x 0</pos_in_world><ori_in_world>1 0 0 0</ori_in_world></obj></scene>")
put("xml", "nan_pose.xml", "<scene><obj><obj_id>3</obj_id><pos_in_world>nan 0 0</pos_in_world><ori_in_world>1 0 0 0</ori_in_world></obj></scene>")
put("xml", "missing_orientation.xml", "<scene><obj><obj_id>3</obj_id><pos_in_world>0 0 0</pos_in_world></obj></scene>")
put("xml", "negative_id.xml", "<scene><obj><obj_id>-7</obj_id><pos_in_world>0 0 0</pos_in_world><ori_in_world>1 0 0 0</ori_in_world></obj></scene>")
put("xml", "entity_bomb.xml", '<?xml version="1.0"?><!DOCTYPE a [<!ENTITY a "aaaaaaaaaa"><!ENTITY b "&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;">]><scene><obj><obj_id>&b;</obj_id></obj></scene>')
put("xml", "mismatched_tags.xml", "<scene><obj></scene></obj>")
put("xml", "binary.xml", b"\xff\xfe\x00<\x00s")

# --- camera files (TOML / JSON): mmgrasp_sensor::camera::parse_camera
cam = "width = 640\nheight = 480\nfx = 600.0\nfy = 600.0\ncx = 320.0\ncy = 240.0\n"
put("camera", "unknown_key.toml", cam + "depth_scale = 0.001\nfxx = 1.0\n")
put("camera", "no_depth_unit.toml", cam)
put("camera", "both_depth_units.toml", cam + "depth_scale = 0.001\nfactor_depth = 1000\n")
put("camera", "nan_focal.toml", cam.replace("fx = 600.0", "fx = nan") + "depth_scale = 0.001\n")
put("camera", "negative_focal.toml", cam.replace("fy = 600.0", "fy = -600.0") + "depth_scale = 0.001\n")
put("camera", "inf_depth_scale.toml", cam + "depth_scale = inf\n")
put("camera", "width_as_string.toml", cam.replace("width = 640", 'width = "640"') + "depth_scale = 0.001\n")
put("camera", "principal_point_outside.toml", cam.replace("cx = 320.0", "cx = 3200.0") + "depth_scale = 0.001\n")
put("camera", "distorted.toml", cam + "depth_scale = 0.001\ncoeffs = [0.1, -0.2, 0, 0, 0]\n")
put("camera", "not_rigid_hand_eye.toml", cam + "depth_scale = 0.001\nbase_from_camera = [[2,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]\n")
put("camera", "hand_eye_3_rows.toml", cam + "depth_scale = 0.001\nbase_from_camera = [[1,0,0,0],[0,1,0,0],[0,0,1,0]]\n")
put("camera", "hand_eye_mm.toml", cam + "depth_scale = 0.001\nbase_from_camera = [[1,0,0,500],[0,1,0,0],[0,0,1,700],[0,0,0,1]]\n")
put("camera", "truncated.json", '{"width": 640, "height": 48')
put("camera", "json_nulls.json", '{"width": null, "height": 480, "fx": 1, "fy": 1, "cx": 0, "cy": 0, "depth_scale": 0.001}')
put("camera", "huge_width.toml", cam.replace("width = 640", "width = 99999999999") + "depth_scale = 0.001\n")
put("camera", "toml_syntax.toml", "width = = 640\n")

# --- gripper files: mmgrasp_sensor::config::parse_config::<GripperSpec> + check
put("gripper", "unknown_key.toml", "max_width_m = 0.085\nfinger_lenght_m = 0.05\n")
put("gripper", "negative_width.toml", "max_width_m = -0.085\n")
put("gripper", "width_in_mm.toml", "max_width_m = 85\n")
put("gripper", "nan_offset.toml", "tcp_offset_m = nan\n")
put("gripper", "bad_axis.toml", 'approach_axis = "y"\n')

# --- instructions: mmgrasp::serve::request::check_instruction
put("instruction", "too_long.txt", "pick up the mug " * 40)
put("instruction", "nul_byte.txt", "pick up\0the mug")
put("instruction", "bell.txt", "pick\x07up")
put("instruction", "escape_sequence.txt", "\x1b[31mred mug")
put("instruction", "not_utf8.txt", b"pick up the \xff\xfe mug")
# --- float depth (TIFF, OpenEXR): mmgrasp_sensor::depth_float::parse_depth_{tiff,exr}
def tiff(width, height, bits, sample_format, strip, strip_count=None, samples=1, offset_shift=0):
    """A little-endian one-strip TIFF whose header says what the arguments say."""
    entries = [
        (256, 4, 1, width), (257, 4, 1, height), (258, 3, 1, bits), (259, 3, 1, 1), (262, 3, 1, 1),
        (273, 4, 1, 0), (277, 3, 1, samples), (278, 4, 1, height),
        (279, 4, 1, len(strip) if strip_count is None else strip_count), (339, 3, 1, sample_format),
    ]
    ifd_size = 2 + 12 * len(entries) + 4
    data_at = 8 + ifd_size
    out = b"II*\0" + struct.pack("<I", 8) + struct.pack("<H", len(entries))
    for tag, kind, count, value in entries:
        if tag == 273:
            value = data_at + offset_shift
        packed = struct.pack("<HI", value, 0)[:4] if kind == 3 else struct.pack("<I", value)
        out += struct.pack("<HHI", tag, kind, count) + packed
    return out + struct.pack("<I", 0) + strip

good_tiff = tiff(2, 2, 32, 3, struct.pack("<4f", 0.5, 0.5, 0.5, 0.5))
put("depth_float", "tiff_magic_only.tiff", b"II*\0")
put("depth_float", "tiff_truncated.tiff", good_tiff[: len(good_tiff) - 6])
put("depth_float", "tiff_100000x100000.tiff", tiff(100000, 100000, 32, 3, b"\0" * 16))
put("depth_float", "tiff_zero_width.tiff", tiff(0, 2, 32, 3, b""))
put("depth_float", "tiff_strip_past_end.tiff", tiff(2, 2, 32, 3, b"\0" * 16, offset_shift=1 << 20))
put("depth_float", "tiff_strip_count_lies.tiff", tiff(2, 2, 32, 3, b"\0" * 16, strip_count=1 << 30))
put("depth_float", "tiff_three_channels.tiff", tiff(2, 2, 32, 3, b"\0" * 48, samples=3))
put("depth_float", "tiff_8_bit.tiff", tiff(2, 2, 8, 1, b"\0" * 4))
put("depth_float", "tiff_millimetres_as_float.tiff", tiff(2, 2, 32, 3, struct.pack("<4f", 600, 600, 600, 600)))
put("depth_float", "tiff_ifd_loop.tiff", b"II*\0" + struct.pack("<I", 8) + struct.pack("<H", 0) + struct.pack("<I", 8))
exr_magic = b"\x76\x2f\x31\x01"
put("depth_float", "exr_magic_only.exr", exr_magic)
put("depth_float", "exr_version_only.exr", exr_magic + struct.pack("<I", 2))
def exr_attr(name, kind, value):
    return name.encode() + b"\0" + kind.encode() + b"\0" + struct.pack("<I", len(value)) + value
huge_window = exr_attr("dataWindow", "box2i", struct.pack("<4i", 0, 0, 99999, 99999))
put("depth_float", "exr_huge_window_truncated.exr", exr_magic + struct.pack("<I", 2) + huge_window)
put("depth_float", "exr_attribute_size_lies.exr", exr_magic + struct.pack("<I", 2) + b"channels\0chlist\0" + struct.pack("<I", 0x7FFFFFFF))
put("depth_float", "exr_bad_version.exr", exr_magic + struct.pack("<I", 99) + b"\0" * 32)

print(f"wrote {sum(1 for _ in root.rglob('*') if _.is_file())} files under {root}")
