#!/usr/bin/python3
"""gen_hash_reference.py — reference XXH64 digits for tests/test_container.c.

The container's checksum is XXH64 (seed 0), implemented in format/container/codec.c.  This
script computes the reference digits with Debian's libxxhash (the upstream implementation,
loaded through ctypes), so the C test compares against an independent implementation.
Input of length n: byte i = (31*i + 7) mod 256.  Output: tests/data/hash/xxh64.txt, lines
"n hex"."""
import ctypes

lib = ctypes.CDLL("libxxhash.so.0")
lib.XXH64.restype = ctypes.c_uint64
lib.XXH64.argtypes = [ctypes.c_char_p, ctypes.c_size_t, ctypes.c_uint64]
lengths = [0, 1, 2, 3, 4, 5, 7, 8, 9, 15, 16, 31, 32, 33, 35, 63, 64, 65, 100, 255, 1000, 4097]
with open("tests/data/hash/xxh64.txt", "w") as f:
    f.write("# XXH64 seed 0 of bytes b[i] = (31*i + 7) mod 256; from libxxhash via "
            "scripts/gen_hash_reference.py\n")
    for n in lengths:
        data = bytes((31 * i + 7) % 256 for i in range(n))
        f.write("%d %016x\n" % (n, lib.XXH64(data, n, 0)))
