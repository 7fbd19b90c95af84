#!/usr/bin/python3
"""gen_demo_light.py — makes the demo's environment map data/demo/studio_small_03_256.hdr.

Reads Poly Haven's CC0 studio_small_03_1k.hdr (1024x512 lat-long, Radiance RGBE with
new-style RLE), downsamples it 4x per axis with solid-angle weights (each source pixel
weighted by the sine of its row's polar angle, so the map's integral of L dω is kept), and
writes a flat (uncompressed) Radiance file of 256x128.  Run once by hand:

    /usr/bin/python3 scripts/gen_demo_light.py \
        ../shared/data/envmaps/polyhaven_1k/studio_small_03_1k.hdr \
        data/demo/studio_small_03_256.hdr

Needs numpy only.  The C build never runs Python.
"""
import sys

import numpy as np


def read_hdr(path):
    """Returns an H x W x 3 float64 array of the Radiance file at path."""
    data = open(path, "rb").read()
    pos = 0
    while True:  # header lines up to the blank line
        end = data.index(b"\n", pos)
        line = data[pos:end]
        pos = end + 1
        if line == b"":
            break
    end = data.index(b"\n", pos)
    dims = data[pos:end].split()
    pos = end + 1
    if dims[0] != b"-Y" or dims[2] != b"+X":
        raise SystemExit("%s: unsupported orientation %r" % (path, dims))
    h, w = int(dims[1]), int(dims[3])
    rgbe = np.zeros((h, w, 4), np.uint8)
    for y in range(h):
        if data[pos] != 2 or data[pos + 1] != 2 or (data[pos + 2] << 8 | data[pos + 3]) != w:
            raise SystemExit("%s: row %d is not new-style RLE" % (path, y))
        pos += 4
        for c in range(4):
            x = 0
            while x < w:
                n = data[pos]
                pos += 1
                if n > 128:
                    n -= 128
                    rgbe[y, x:x + n, c] = data[pos]
                    pos += 1
                else:
                    rgbe[y, x:x + n, c] = np.frombuffer(data[pos:pos + n], np.uint8)
                    pos += n
                x += n
    e = rgbe[:, :, 3].astype(np.int32)
    scale = np.where(e > 0, np.ldexp(1.0, e - 136), 0.0)
    return rgbe[:, :, :3].astype(np.float64) * scale[:, :, None]


def write_hdr(path, img):
    """Writes img (H x W x 3, non-negative) as a flat Radiance RGBE file."""
    h, w, _ = img.shape
    m = img.max(axis=2)
    mant, ex = np.frexp(m)
    rgbe = np.zeros((h, w, 4), np.uint8)
    ok = m > 1e-32
    f = np.where(ok, mant * 256.0 / np.where(ok, m, 1.0), 0.0)
    for c in range(3):
        rgbe[:, :, c] = np.clip(np.floor(img[:, :, c] * f), 0, 255).astype(np.uint8)
    rgbe[:, :, 3] = np.where(ok, ex + 128, 0).astype(np.uint8)
    with open(path, "wb") as fp:
        fp.write(b"#?RADIANCE\n# triwave demo light: studio_small_03 (Poly Haven, CC0), "
                 b"256x128, solid-angle-weighted 4x downsample\nFORMAT=32-bit_rle_rgbe\n\n")
        fp.write(b"-Y %d +X %d\n" % (h, w))
        fp.write(rgbe.tobytes())


def main():
    src, dst = sys.argv[1], sys.argv[2]
    img = read_hdr(src)
    h, w, _ = img.shape
    f = 4
    theta = (np.arange(h) + 0.5) / h * np.pi
    wt = np.sin(theta)[:, None, None]
    num = (img * wt).reshape(h // f, f, w // f, f, 3).sum(axis=(1, 3))
    den = np.broadcast_to(wt, (h, w, 1)).reshape(h // f, f, w // f, f, 1).sum(axis=(1, 3))
    out = num / den
    write_hdr(dst, out)
    tot_in = (img * wt).sum() / (img.shape[0] * img.shape[1])
    tot_out = (out * np.sin((np.arange(h // f) + 0.5) / (h // f) * np.pi)[:, None, None]).sum()
    tot_out /= out.shape[0] * out.shape[1]
    print("%s: %dx%d -> %dx%d, mean sin-weighted radiance %.6g -> %.6g" %
          (dst, w, h, w // f, h // f, tot_in, tot_out))


if __name__ == "__main__":
    main()
