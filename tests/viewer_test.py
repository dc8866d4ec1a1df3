#!/usr/bin/env python3
"""The viewer in a real browser: `nerfcl view` on a trained run, the page
opened in headless Chromium through its DevTools protocol (a minimal
WebSocket client below: the standard library has none), the camera dragged
with real mouse events through the page's own controls, the refined frame
captured and compared with `nerfcl render --camera` of the camera the page
reports; then hostile requests, after which the server still renders.

usage: viewer_test.py NERFCL IMGPSNR DATA TMP
Exit 0 pass, 1 fail, 77 skipped (no chromium: said so)."""
import base64
import json
import re
import os
import shutil
import socket
import struct
import subprocess
import sys
import time
import urllib.error
import urllib.request

passed = failed = 0


def check(ok, what):
    global passed, failed
    if ok:
        passed += 1
    else:
        failed += 1
        print("FAIL: " + what, flush=True)


class WebSocket:
    """RFC 6455, client side, text frames: enough for DevTools."""

    def __init__(self, url):
        assert url.startswith("ws://")
        hostport, path = url[5:].split("/", 1)
        host, port = hostport.split(":")
        self.s = socket.create_connection((host, int(port)), timeout=60)
        key = base64.b64encode(os.urandom(16)).decode()
        self.s.sendall(("GET /%s HTTP/1.1\r\nHost: %s\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                        "Sec-WebSocket-Key: %s\r\nSec-WebSocket-Version: 13\r\n\r\n" % (path, hostport, key)).encode())
        head = b""
        while b"\r\n\r\n" not in head:
            chunk = self.s.recv(1)
            if not chunk:
                raise IOError("websocket: connection closed during the handshake")
            head += chunk
        if b" 101 " not in head.split(b"\r\n")[0]:
            raise IOError("websocket: handshake refused: %r" % head[:80])

    def _read(self, n):
        b = b""
        while len(b) < n:
            chunk = self.s.recv(n - len(b))
            if not chunk:
                raise IOError("websocket: closed")
            b += chunk
        return b

    def send(self, text):
        data = text.encode()
        hdr = bytes([0x81])
        n = len(data)
        if n < 126:
            hdr += bytes([0x80 | n])
        elif n < 65536:
            hdr += bytes([0x80 | 126]) + struct.pack(">H", n)
        else:
            hdr += bytes([0x80 | 127]) + struct.pack(">Q", n)
        mask = os.urandom(4)
        self.s.sendall(hdr + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(data)))

    def recv(self):
        msg = b""
        while True:
            b0, b1 = self._read(2)
            n = b1 & 0x7F
            if n == 126:
                n = struct.unpack(">H", self._read(2))[0]
            elif n == 127:
                n = struct.unpack(">Q", self._read(8))[0]
            data = self._read(n)
            op = b0 & 0x0F
            if op == 9:  # ping: answer, keep reading
                continue
            msg += data
            if b0 & 0x80:
                return msg.decode()


class DevTools:
    def __init__(self, ws):
        self.ws, self.id = ws, 0

    def call(self, method, **params):
        self.id += 1
        self.ws.send(json.dumps({"id": self.id, "method": method, "params": params}))
        while True:
            m = json.loads(self.ws.recv())
            if m.get("id") == self.id:
                if "error" in m:
                    raise RuntimeError("%s: %s" % (method, m["error"]))
                return m.get("result", {})

    def js(self, expr):
        r = self.call("Runtime.evaluate", expression=expr, returnByValue=True)
        return r.get("result", {}).get("value")

    def wait(self, expr, seconds):
        t = time.time() + seconds
        while time.time() < t:
            if self.js(expr):
                return True
            time.sleep(0.2)
        return False


def http(url, method="GET", headers=None):
    req = urllib.request.Request(url, method=method, headers=headers or {})
    try:
        with urllib.request.urlopen(req, timeout=30) as r:
            return r.status, r.read()
    except urllib.error.HTTPError as e:
        return e.code, e.read()
    except (urllib.error.URLError, ConnectionError, socket.timeout) as e:
        return -1, str(e).encode()


def main():
    nerfcl, imgpsnr, data, tmp = sys.argv[1:5]
    chrome = shutil.which("chromium") or shutil.which("chromium-browser")
    if not chrome:
        print("SKIP: no chromium on this machine (apt-get install chromium); the browser test did not run")
        return 77
    tmp = os.path.join(tmp, "viewer-test")
    shutil.rmtree(tmp, ignore_errors=True)
    os.makedirs(tmp)
    run = os.path.join(tmp, "run")
    r = subprocess.run([nerfcl, "train", data, "--out", run, "--preset", "fast", "--downscale", "4", "--iters", "150",
                        "--set", "eval_every=0"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    check(r.returncode == 0, "a short run to view (exit %d)" % r.returncode)
    view = subprocess.Popen([nerfcl, "view", run, "--port", "0"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
    line = view.stdout.readline()
    check(line.startswith("viewer: http://127.0.0.1:"), "nerfcl view says where it listens, on loopback: " + line.strip())
    port = int(line.split("127.0.0.1:")[1].split("/")[0]) if "127.0.0.1:" in line else 0
    base = "http://127.0.0.1:%d" % port
    prof = os.path.join(tmp, "profile")
    browser = subprocess.Popen([chrome, "--headless=new", "--no-sandbox", "--disable-gpu", "--no-first-run",
                                "--user-data-dir=" + prof, "--remote-debugging-port=0", "--window-size=900,800",
                                "about:blank"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        port_file = os.path.join(prof, "DevToolsActivePort")
        t = time.time() + 60
        while time.time() < t and not os.path.exists(port_file):
            time.sleep(0.2)
        time.sleep(0.5)
        dport = int(open(port_file).read().split()[0])
        pages = json.loads(urllib.request.urlopen("http://127.0.0.1:%d/json/list" % dport, timeout=30).read())
        page = [p for p in pages if p.get("type") == "page"][0]
        dt = DevTools(WebSocket(page["webSocketDebuggerUrl"]))
        dt.call("Page.enable")
        dt.call("Page.navigate", url=base + "/")
        check(dt.wait("window.viewerState && window.viewerState.refined", 120), "the page shows a refined first frame")
        cam0 = dt.js("JSON.stringify(window.viewerState.camera)")
        rect = json.loads(dt.js("JSON.stringify(document.getElementById('view').getBoundingClientRect())"))
        x, y = rect["x"] + rect["width"] / 2, rect["y"] + rect["height"] / 2
        # a drag through the page's controls: press, move in steps, release
        dt.call("Input.dispatchMouseEvent", type="mousePressed", x=x, y=y, button="left", buttons=1, clickCount=1)
        for k in range(1, 11):
            dt.call("Input.dispatchMouseEvent", type="mouseMoved", x=x + 6 * k, y=y + 2 * k, button="left", buttons=1)
            time.sleep(0.03)
        dt.call("Input.dispatchMouseEvent", type="mouseReleased", x=x + 60, y=y + 20, button="left", buttons=0,
                clickCount=1)
        time.sleep(0.3)
        check(dt.wait("window.viewerState.refined", 120), "refined again after the drag")
        cam1 = dt.js("JSON.stringify(window.viewerState.camera)")
        check(cam1 and cam1 != cam0, "the drag moved the camera")
        shot = dt.call("Page.captureScreenshot", format="png",
                       clip={"x": rect["x"], "y": rect["y"], "width": rect["width"], "height": rect["height"],
                             "scale": 1})
        shot_path = os.path.join(tmp, "screenshot.png")
        open(shot_path, "wb").write(base64.b64decode(shot["data"]))
        cam_path = os.path.join(tmp, "camera.json")
        open(cam_path, "w").write(cam1 or "{}")
        # the controls draw the training cameras over the frame: off for the comparison
        r = subprocess.run([nerfcl, "render", run, "--camera", cam_path, "--out", os.path.join(tmp, "render")],
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        check(r.returncode == 0, "nerfcl render --camera of the page's camera (exit %d: %s)" % (r.returncode,
                                                                                             r.stdout.strip()[-200:]))
        dt.js("document.getElementById('frust').checked = false; window.viewerState.refined = false; "
              "document.getElementById('frust').dispatchEvent(new Event('change')); true")
        shot = dt.call("Page.captureScreenshot", format="png",
                       clip={"x": rect["x"], "y": rect["y"], "width": rect["width"], "height": rect["height"],
                             "scale": 1})
        clean_path = os.path.join(tmp, "screenshot_clean.png")
        open(clean_path, "wb").write(base64.b64decode(shot["data"]))
        p = subprocess.run([imgpsnr, clean_path, os.path.join(tmp, "render", "camera_0000.png")],
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        psnr = float(p.stdout) if p.returncode == 0 else 0.0
        # the page draws the server's bytes as they are: measured identical
        # (99 dB here); 45 dB, not the 30, since a swap of red and
        # blue on this mostly grey scene still gives 38 dB
        check(psnr >= 45.0, "the browser's refined frame against nerfcl render of its camera: %.2f dB (>= 45; %s)"
              % (psnr, p.stdout.strip()))
        print("viewer: screenshot vs render %.2f dB (%dx%d)" % (psnr, rect["width"], rect["height"]), flush=True)
        # hostile requests: each answered with an error, the server keeps rendering
        good = "c2w=1,0,0,0,0,1,0,0,0,0,1,4&fx=50&fy=50&w=32&h=32"
        cases = [("/api/render?c2w=1,0,0,0,0,1,0,0,0,0,1,nan&fx=50&fy=50&w=32&h=32", "GET", 400, "a NaN in the camera"),
                 ("/api/render?c2w=2,0,0,0,0,1,0,0,0,0,1,4&fx=50&fy=50&w=32&h=32", "GET", 400, "a non-rotation"),
                 ("/api/render?" + good.replace("w=32", "w=100000"), "GET", 400, "an oversized image"),
                 ("/api/render?c2w=1,0,0", "GET", 400, "too few numbers"),
                 ("/api/render?" + good + "&mode=x", "GET", 400, "an unknown mode"),
                 ("/../../etc/passwd", "GET", 404, "path traversal"),
                 ("/api/render?" + good, "POST", 405, "a POST"),
                 ("/nothing", "GET", 404, "an unknown path")]
        for path, method, want, what in cases:
            code, _ = http(base + path, method)
            check(code == want, "%s: HTTP %d (want %d)" % (what, code, want))
        code, _ = http(base + "/api/render?c2w=" + "1," * 5000 + "1&fx=1&fy=1&w=8&h=8")
        check(code in (400, 413, 414, 431), "an oversized query: HTTP %d" % code)
        code, _ = http(base + "/", headers={"X-Big": "a" * 60000})
        check(code in (400, 413, 431, -1), "oversized headers: HTTP %d" % code)
        code, body = http(base + "/api/render?" + good)
        check(code == 200 and len(body) == 32 * 32 * 3, "still rendering after all that (HTTP %d, %d bytes)"
              % (code, len(body)))
        check(view.poll() is None, "nerfcl view is still running")
    finally:
        browser.terminate()
        try:
            browser.wait(10)
        except subprocess.TimeoutExpired:
            browser.kill()
        view.terminate()
        try:
            view.wait(10)
        except subprocess.TimeoutExpired:
            view.kill()
    check(view.returncode == 0, "nerfcl view stops cleanly on SIGTERM (exit %s)" % view.returncode)
    # train --view: renders served between steps while a client keeps asking;
    # the checkpoint is the same bytes as a run without the viewer
    base_args = ["train", data, "--preset", "fast", "--downscale", "4", "--iters", "60", "--set", "eval_every=0"]
    plain = subprocess.run([nerfcl] + base_args + ["--out", os.path.join(tmp, "plain")], stdout=subprocess.PIPE,
                           stderr=subprocess.STDOUT, text=True)
    tv = subprocess.Popen([nerfcl] + base_args + ["--out", os.path.join(tmp, "viewed"), "--view", "--port", "0"],
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines, got = [], [0]
    for line in tv.stdout:
        lines.append(line)
        if line.startswith("viewer: http://127.0.0.1:"):
            vbase = "http://127.0.0.1:%d" % int(line.split("127.0.0.1:")[1].split("/")[0])
            break
    else:
        vbase = None
    check(vbase is not None, "train --view says where it listens")
    import threading
    stop = [False]

    def hammer():
        while not stop[0] and vbase:
            code, body = http(vbase + "/api/render?c2w=1,0,0,0,0,1,0,0,0,0,1,4&fx=40&fy=40&w=24&h=24")
            if code == 200 and len(body) == 24 * 24 * 3:
                got[0] += 1
            elif code == -1:
                break

    th = threading.Thread(target=hammer)
    th.start()
    rest = tv.stdout.read()
    tv.wait()
    stop[0] = True
    th.join(30)
    out = "".join(lines) + rest
    check(tv.returncode == 0 and plain.returncode == 0, "both runs finish (exit %s, %s)" % (tv.returncode,
                                                                                         plain.returncode))
    frames = [l for l in out.split("\n") if l.startswith("viewer: ") and "frames rendered while training" in l]
    nframes = int(frames[0].split()[1]) if frames else 0
    check(nframes >= 1 and got[0] >= 1, "renders were served while training (%d frames; the client got %d)"
          % (nframes, got[0]))
    check(re.search(r"eta \d+s  view \d+ frames \d+%", out) is not None, "the progress line shows the viewer's cost")
    a = open(os.path.join(tmp, "plain", "ckpt.safetensors"), "rb").read()
    b = open(os.path.join(tmp, "viewed", "ckpt.safetensors"), "rb").read()
    check(a == b, "train --view with renders between steps = the same run without it, byte for byte")
    print("viewer_test: %d passed, %d failed" % (passed, failed))
    return 0 if failed == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
