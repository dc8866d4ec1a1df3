#!/usr/bin/env python3
"""ply_frustum.py MESH.ply RUN: the exported mesh of a
forward-facing (NDC) run lies in the world where the NDC cube is: every
vertex in front of the near plane (z <= -near, the cameras looking down -z
in the run's frame) and inside the first camera's NDC frustum (its intrinsics from RUN/cameras.json,
the refinement's focal scale taken out), projected
independently of the exporter (X = -2 fx x / (w z), Y = -2 fy y / (h z),
Z = 1 + 2 near / z, each in [-1, 1]).  Prints the vertex count, the depth
range and the worst NDC coordinate; exits 1 when a vertex is outside."""
import json, struct, sys

path, run = sys.argv[1], sys.argv[2]
near = float(json.load(open(run + "/config.json"))["ndc_near"])
cams = json.load(open(run + "/cameras.json"))
w, h = float(cams["w"]), float(cams["h"])
fx, fy = cams["fl_x"] / cams["focal_scale"], cams["fl_y"] / cams["focal_scale"]
data = open(path, "rb").read()
end = data.index(b"end_header\n") + len(b"end_header\n")
header = data[:end].decode("ascii").splitlines()
assert "format binary_little_endian 1.0" in header, "not binary little-endian PLY"
sizes = {"float": "f", "float32": "f", "uchar": "B", "uint8": "B", "int": "i", "double": "d"}
n, props, elem = 0, [], None
for line in header:
    t = line.split()
    if t[:1] == ["element"]:
        elem = t[1]
        if elem == "vertex":
            n = int(t[2])
    elif t[:1] == ["property"] and elem == "vertex":
        props.append((t[2], sizes[t[1]]))
fmt = "<" + "".join(p[1] for p in props)
stride = struct.calcsize(fmt)
names = [p[0] for p in props]
ix, iy, iz = names.index("x"), names.index("y"), names.index("z")
if n == 0:
    print("no vertices")
    sys.exit(1)
worst, zmin, zmax = 0.0, float("inf"), -float("inf")
bad = 0
for k in range(n):
    v = struct.unpack_from(fmt, data, end + k * stride)
    x, y, z = v[ix], v[iy], v[iz]
    zmin, zmax = min(zmin, z), max(zmax, z)
    if not z <= -near * 0.999:
        bad += 1
        continue
    X, Y, Z = -2 * fx * x / (w * z), -2 * fy * y / (h * z), 1 + 2 * near / z
    m = max(abs(X), abs(Y), abs(Z))
    worst = max(worst, m)
    bad += m > 1.001
print(f"{n} vertices, z from {zmin:.4g} to {zmax:.4g}, worst NDC coordinate {worst:.4f}, {bad} outside")
sys.exit(1 if bad else 0)
