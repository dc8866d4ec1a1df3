#!/usr/bin/env python3
"""A picture of an exported mesh for the README: its triangles rasterised
with a z-buffer from a camera looking at the mesh's centre, each shaded by
its vertex colours times a headlight (|n . view|).  Needs numpy and Pillow
(bench/run's venv has them after `pip install numpy pillow`).

usage: mesh_picture.py MESH.ply OUT.png [SIZE] [AZIMUTH_DEG] [ELEVATION_DEG]"""
import math
import struct
import sys

import numpy as np
from PIL import Image


def read_ply(path):
    """nerfcl's binary PLY: x y z [nx ny nz] [red green blue], uchar-count int faces."""
    b = open(path, 'rb').read()
    end = b.index(b'end_header\n') + len(b'end_header\n')
    head = b[:end].decode().split('\n')
    nv = nf = 0
    props, cur = [], None
    for line in head:
        w = line.split()
        if w[:2] == ['element', 'vertex']:
            nv, cur = int(w[2]), 'v'
        elif w[:2] == ['element', 'face']:
            nf, cur = int(w[2]), 'f'
        elif w and w[0] == 'property' and cur == 'v':
            props.append((w[2], w[1]))
    dt = np.dtype([(n, '<f4' if t == 'float' else 'u1') for n, t in props])
    v = np.frombuffer(b, dtype=dt, count=nv, offset=end)
    f = np.frombuffer(b, dtype=np.dtype([('n', 'u1'), ('i', '<i4', 3)]), count=nf,
                      offset=end + nv * dt.itemsize)['i']
    xyz = np.stack([v['x'], v['y'], v['z']], 1).astype(np.float64)
    rgb = np.stack([v['red'], v['green'], v['blue']], 1) / 255.0 if 'red' in v.dtype.names else np.full((nv, 3), 0.8)
    return xyz, rgb, f


def main():
    src, out = sys.argv[1], sys.argv[2]
    size = int(sys.argv[3]) if len(sys.argv) > 3 else 400
    az = math.radians(float(sys.argv[4])) if len(sys.argv) > 4 else math.radians(30)
    el = math.radians(float(sys.argv[5])) if len(sys.argv) > 5 else math.radians(25)
    xyz, rgb, tris = read_ply(src)
    ctr = 0.5 * (xyz.min(0) + xyz.max(0))
    rad = np.linalg.norm(xyz - ctr, axis=1).max()
    back = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])  # z up
    eye = ctr + 2.6 * rad * back
    right = np.cross([0, 0, 1], back)
    right /= np.linalg.norm(right)
    up = np.cross(back, right)
    p = xyz - eye
    cx, cy, cz = p @ right, p @ up, -(p @ back)  # camera coordinates, depth cz > 0
    f = 0.5 * size / math.tan(math.radians(20))
    u, v = 0.5 * size + f * cx / cz, 0.5 * size - f * cy / cz
    img = np.full((size, size, 3), 1.0)
    zbuf = np.full((size, size), np.inf)
    a, b, c = tris[:, 0], tris[:, 1], tris[:, 2]
    n = np.cross(xyz[b] - xyz[a], xyz[c] - xyz[a])
    n /= np.linalg.norm(n, axis=1, keepdims=True) + 1e-30
    shade = 0.25 + 0.75 * np.abs(n @ back)
    col = (rgb[a] + rgb[b] + rgb[c]) / 3 * shade[:, None]
    for t in np.argsort(-(cz[a] + cz[b] + cz[c])):  # far to near; the z-buffer settles ties
        ia, ib, ic = a[t], b[t], c[t]
        x0, x1 = int(max(0, math.floor(min(u[ia], u[ib], u[ic])))), int(min(size - 1, math.ceil(max(u[ia], u[ib], u[ic]))))
        y0, y1 = int(max(0, math.floor(min(v[ia], v[ib], v[ic])))), int(min(size - 1, math.ceil(max(v[ia], v[ib], v[ic]))))
        if x1 < x0 or y1 < y0 or min(cz[ia], cz[ib], cz[ic]) <= 0:
            continue
        xs, ys = np.meshgrid(np.arange(x0, x1 + 1) + 0.5, np.arange(y0, y1 + 1) + 0.5)
        d = (v[ib] - v[ic]) * (u[ia] - u[ic]) + (u[ic] - u[ib]) * (v[ia] - v[ic])
        if abs(d) < 1e-12:
            continue
        l1 = ((v[ib] - v[ic]) * (xs - u[ic]) + (u[ic] - u[ib]) * (ys - v[ic])) / d
        l2 = ((v[ic] - v[ia]) * (xs - u[ic]) + (u[ia] - u[ic]) * (ys - v[ic])) / d
        l3 = 1 - l1 - l2
        inside = (l1 >= 0) & (l2 >= 0) & (l3 >= 0)
        z = l1 * cz[ia] + l2 * cz[ib] + l3 * cz[ic]
        zb = zbuf[y0:y1 + 1, x0:x1 + 1]
        win = inside & (z < zb)
        zb[win] = z[win]
        img[y0:y1 + 1, x0:x1 + 1][win] = col[t]
    Image.fromarray((np.clip(img, 0, 1) * 255 + 0.5).astype(np.uint8)).save(out)
    print('%s: %d triangles from %s' % (out, len(tris), src))


if __name__ == '__main__':
    main()
