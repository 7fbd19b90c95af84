"""Hostile files and misuse: truncated files, every single-bit flip of the golden tensor and
scene (at one bit per byte), wrong kinds, missing files, bad arguments and use after close
raise TriwaveError subclasses and never crash.  The file loops run in a child process, so a
crash is reported as a failure (with its signal) instead of killing the test run.  A flipped
file that still verifies must give back the original values (checksums cover every stored
byte), so a flip is either reported or harmless."""

import json
import os
import subprocess
import sys
import textwrap
import unittest


from twtest import GOLDEN, HERE, TempDir, triwave

HAAR = os.path.join(GOLDEN, "haar_L2.tw")
SCENE = os.path.join(GOLDEN, "scene_v1_0.tws")

CHILD = textwrap.dedent(r'''
    import json, os, sys
    sys.path.insert(0, sys.argv[1])
    import twtest
    from twtest import triwave
    import numpy as np
    src, work, mode = sys.argv[2], sys.argv[3], sys.argv[4]
    data = open(src, "rb").read()

    def read_all(path):
        """Everything the module can read from path (raises TriwaveError on bad bytes)."""
        with triwave.open(path) as h:
            if isinstance(h, triwave.Tensor):
                h.verify()
                e = h.entries(merge=True)
                h.block(len(h) - 1)
                v = [h.get(0, 0, 0), h.get(1, 1, 0)]
                return [e.i.tolist(), e.j.tolist(), e.k.tolist(), e.value.tolist(), v,
                        h.params, sorted(h.metadata)]
            out = [h.info, h.v(), [h.rho(k) for k in range(len(h.views))]]
            if h.info["reference_level"]:
                out.append(h.reference())
            return [repr(x) for x in out]

    original = read_all(src)
    cases = []
    if mode == "flip":
        cases = [(p, bytes(data[:p]) + bytes([data[p] ^ (1 << (p % 8))]) + data[p + 1:])
                 for p in range(len(data))]
    else:
        cuts = sorted({0, 1, 8, 63, 64, 65, 127, 128, len(data) // 3, len(data) // 2,
                       len(data) - 65, len(data) - 64, len(data) - 8, len(data) - 1})
        cases = [(c, data[:c]) for c in cuts if 0 <= c < len(data)]
    counts = {"raised": 0, "harmless": 0, "changed": []}
    path = os.path.join(work, "hostile" + os.path.splitext(src)[1])
    for where, blob in cases:
        with open(path, "wb") as f:
            f.write(blob)
        try:
            got = read_all(path)
        except triwave.TriwaveError as e:
            assert e.message and isinstance(e.code, int), (where, e)
            counts["raised"] += 1
            continue
        if got == original:
            counts["harmless"] += 1
        else:
            counts["changed"].append(where)
    print(json.dumps(counts))
''')


def run_child(src, mode):
    with TempDir(memory=True) as work:
        p = subprocess.run([sys.executable, "-c", CHILD, HERE, src, work, mode],
                           capture_output=True, text=True, timeout=600)
    if p.returncode != 0:
        raise AssertionError("child (%s %s) exited %d (negative = signal): %s"
                             % (mode, os.path.basename(src), p.returncode, p.stderr[-2000:]))
    return json.loads(p.stdout.strip().splitlines()[-1])


class TestHostileFiles(unittest.TestCase):
    def test_truncated(self):
        for src in (HAAR, SCENE):
            with self.subTest(os.path.basename(src)):
                r = run_child(src, "truncate")
                self.assertEqual(r["harmless"], 0, r)
                self.assertEqual(r["changed"], [], r)
                self.assertGreaterEqual(r["raised"], 10)

    def test_every_byte_flipped(self):
        for src in (HAAR, SCENE):
            with self.subTest(os.path.basename(src)):
                r = run_child(src, "flip")
                self.assertEqual(r["changed"], [], "flips that changed values unnoticed")
                self.assertGreater(r["raised"], 0.5 * os.path.getsize(src), r)

    def test_wrong_kind(self):
        with self.assertRaises(triwave.CorruptFileError) as cm:
            triwave.Tensor(SCENE)
        self.assertIn("not a tensor", cm.exception.message)
        with self.assertRaises(triwave.TriwaveError):
            triwave.Scene(HAAR)
        bare = os.path.join(GOLDEN, "container_v1.tw")  # kind scene, no scene metadata
        with triwave.Container(bare) as c:
            self.assertEqual((c.kind, len(c)), ("scene", 6))
        with self.assertRaises(triwave.CorruptFileError) as cm:
            triwave.open(bare)
        self.assertIn("scene.format", cm.exception.message)
        with TempDir() as d:
            text = os.path.join(d, "notes.twt")
            with open(text, "w") as f:
                f.write("not a triwave file\n" * 10)
            with self.assertRaises(triwave.CorruptFileError) as cm:
                triwave.open(text)
            self.assertIn(text, cm.exception.message)
            empty = os.path.join(d, "empty.tw")
            open(empty, "wb").close()
            with self.assertRaises(triwave.TriwaveError):
                triwave.open(empty)
            with self.assertRaises(triwave.TriwaveError):
                triwave.open(d)  # a directory

    def test_missing_file(self):
        with self.assertRaises(triwave.TriwaveIOError) as cm:
            triwave.open("/nonexistent/x.twt")
        self.assertIsInstance(cm.exception, OSError)
        self.assertEqual(cm.exception.code, 3)
        self.assertIn("/nonexistent/x.twt", str(cm.exception))


class TestMisuse(unittest.TestCase):
    def test_after_close(self):
        t = triwave.open(HAAR)
        c = t.container
        t.close()
        t.close()  # twice is fine
        self.assertTrue(t.closed)
        calls = [lambda: t.get(0, 0, 0), lambda: t[0, 0, 0], lambda: t.entries(),
                 lambda: len(t), lambda: list(t), lambda: t.block(0), lambda: t.levels,
                 lambda: t.metadata, lambda: t.params, lambda: t.container, lambda: t.verify(),
                 lambda: t.__enter__()]
        for call in calls:
            with self.assertRaises(triwave.ClosedError):
                call()
        self.assertEqual(len(c), 42)  # the container's own reference is still good
        c.close()
        with self.assertRaises(triwave.ClosedError):
            c.view(1)
        s = triwave.open(SCENE)
        s.close()
        for call in (s.v, s.rho, lambda: s.info, lambda: len(s), lambda: s.chunk(0),
                     s.reference, lambda: s.views):
            with self.assertRaises(triwave.ClosedError):
                call()

    def test_close_inside_iteration(self):
        t = triwave.open(HAAR)
        it = iter(t)
        next(it)
        t.close()
        with self.assertRaises(triwave.ClosedError):
            next(it)

    def test_with_closes(self):
        with triwave.open(HAAR) as t:
            self.assertFalse(t.closed)
        self.assertTrue(t.closed)
        with self.assertRaises(triwave.ClosedError):
            t.get(0, 0, 0)

    def test_bad_arguments(self):
        with triwave.open(HAAR) as t:
            for ijk in ((-1, 0, 0), (2 ** 32, 0, 0), (0, 2 ** 64 + 5, 0), (16, 0, 0)):
                with self.subTest(ijk), self.assertRaises(triwave.RangeError) as cm:
                    t.get(*ijk)
                self.assertIsInstance(cm.exception, IndexError)
            with self.assertRaises(TypeError):
                t.get(1.5, 0, 0)
            with self.assertRaises(TypeError):
                t[0, 0]
            for b in (-1, len(t), 2 ** 70):
                with self.assertRaises(triwave.RangeError):
                    t.block(b)
            c = t.container
            with self.assertRaises(triwave.RangeError):
                c.view(len(c))
            with self.assertRaises(triwave.NotFoundError):
                c.find(0x0101, 12345)
            self.assertEqual(c.block_info(c.find(0x0101, 0)).kind, 0x0101)
            with self.assertRaises(triwave.RangeError):
                c.find(-1, 0)
            c.close()
        with triwave.open(SCENE) as s:
            with self.assertRaises(triwave.RangeError):
                s.rho(1)
            with self.assertRaises(triwave.RangeError):
                s.chunk(len(s))
            with self.assertRaises(ValueError):
                s.kept_energy("x")

    def test_exception_classes(self):
        from triwave._errors import error_for
        pairs = {1: ValueError, 2: MemoryError, 3: OSError, 6: LookupError, 8: IndexError}
        for code in range(1, 11):
            e = error_for(code, "m")
            self.assertIsInstance(e, triwave.TriwaveError)
            self.assertEqual((e.code, e.message), (code, "m"))
            if code in pairs:
                self.assertIsInstance(e, pairs[code])
        self.assertEqual(len({type(error_for(c, "")) for c in range(1, 11)}), 10)
        self.assertIs(type(error_for(99, "x")), triwave.TriwaveError)

    def test_library_messages_come_through(self):
        with triwave.open(HAAR) as t:
            with self.assertRaises(triwave.RangeError) as cm:
                t.get(16, 0, 0)
            self.assertIn("not below 4^2 = 16", cm.exception.message)
            self.assertIn(HAAR, cm.exception.message)


if __name__ == "__main__":
    unittest.main()
