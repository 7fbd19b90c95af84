"""Zero-copy views and their lifetime, proven from outside the module: the array's buffer
address lies inside the file's mapping as /proc/self/maps lists it, at the block's byte
offset (from the container table); the mapping outlives close() while a view exists and is
gone once the last view is collected; views are read-only."""

import gc
import os
import unittest

import numpy as np

from twtest import GOLDEN, triwave

HAAR = os.path.join(GOLDEN, "haar_L2.tw")


def mappings(path):
    """Returns [(start, end, file_offset)] of the mappings of `path` in this process."""
    real = os.path.realpath(path)
    out = []
    with open("/proc/self/maps") as f:
        for line in f:
            parts = line.split(None, 5)
            if len(parts) == 6 and parts[5].strip() == real:
                lo, hi = (int(x, 16) for x in parts[0].split("-"))
                out.append((lo, hi, int(parts[2], 16)))
    return out


def file_position(path, addr):
    """Returns the file offset that address addr maps to, or None if outside every map."""
    for lo, hi, off in mappings(path):
        if lo <= addr < hi:
            return off + addr - lo
    return None


def raw_blocks(c):
    return [b for b in c if b.codec == "raw" and b.count > 0]


class TestZeroCopy(unittest.TestCase):
    def test_view_address_is_in_the_map_at_the_block_offset(self):
        with triwave.open(HAAR) as t:
            c = t.container
            raws = raw_blocks(c)
            self.assertGreater(len(raws), 10)
            for b in raws:
                v = c.view(b.index)
                addr = v.__array_interface__["data"][0]
                self.assertEqual(file_position(HAAR, addr), b.offset, b)
                self.assertEqual(v.dtype, b.dtype)
                self.assertEqual(len(v), b.count)
                np.testing.assert_array_equal(v, c.read(b.index))
                with open(HAAR, "rb") as f:
                    f.seek(b.offset)
                    disk = np.frombuffer(f.read(b.stored_size), b.dtype)
                np.testing.assert_array_equal(v, disk)
            c.close()

    def test_compressed_block_has_no_view(self):
        with triwave.open(HAAR) as t, t.container as c:
            z = [b for b in c if b.codec == "zstd"]
            self.assertTrue(z)
            with self.assertRaises(triwave.UnsupportedError):
                c.view(z[0].index)
            self.assertEqual(len(c.read(z[0].index)), z[0].count)

    def test_borrowed_tensor_values_are_in_the_map(self):
        with triwave.open(HAAR) as t:
            borrowed = 0
            for b in range(len(t)):
                sb = t.block(b)
                if sb.borrowed:
                    borrowed += 1
                    pos = file_position(HAAR, sb.value.__array_interface__["data"][0])
                    self.assertIsNotNone(pos)
                    self.assertFalse(sb.value.flags.writeable)
            self.assertGreater(borrowed, 0)

    def test_views_keep_the_map_alive_and_release_it(self):
        gc.collect()
        self.assertEqual(mappings(HAAR), [])
        t = triwave.open(HAAR)
        c = t.container
        b = raw_blocks(c)[-1]
        v = c.view(b.index)
        copy = np.array(v)
        sb = next(t.block(i) for i in range(len(t)) if t.block(i).borrowed)
        t.close()
        c.close()
        del t, c
        gc.collect()
        self.assertNotEqual(mappings(HAAR), [], "the map went away under a live view")
        np.testing.assert_array_equal(v, copy)
        self.assertTrue(np.all(np.isfinite(sb.value)))
        del v
        gc.collect()
        self.assertNotEqual(mappings(HAAR), [], "the tensor block's view still holds it")
        del sb
        gc.collect()
        self.assertEqual(mappings(HAAR), [], "the last view did not release the map")

    def test_views_are_read_only(self):
        with triwave.open(HAAR) as t, t.container as c:
            v = c.view(raw_blocks(c)[0].index)
            self.assertFalse(v.flags.writeable)
            with self.assertRaises(ValueError):
                v[0] = 1
            with self.assertRaises(ValueError):
                v.flags.writeable = True

    def test_scene_mesh_arrays_outlive_close(self):
        path = os.path.join(GOLDEN, "scene_v1_0.tws")
        s = triwave.open(path)
        pos, tri = s.positions, s.triangles
        want = np.array(pos)
        s.close()
        gc.collect()
        np.testing.assert_array_equal(pos, want)
        self.assertEqual(tri.shape, (8, 3))
        with self.assertRaises(triwave.ClosedError):
            s.positions


if __name__ == "__main__":
    unittest.main()
