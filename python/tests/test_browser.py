"""`volshade serve` driven in a real browser: headless Chromium through
chromedriver (Debian's chromium and chromium-driver, selenium from PyPI).

Loads the page, drags to rotate, drags a point of the transfer-function
editor, presses the screenshot button and compares the downloaded PNG with
`volshade render` run with the command the page shows (the same bytes);
refuses missing and wrong tokens and a 10 MB WebSocket message while the
other tabs go on; four tabs get their own frames; prints the latency from
a drag to its frame and the server's memory over 1,000 frames.
"""

import base64
import os
import shlex
import shutil
import signal
import subprocess
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest

webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is not installed (.ci/run installs it)")
from selenium.webdriver.chrome.options import Options  # noqa: E402
from selenium.webdriver.chrome.service import Service  # noqa: E402
from selenium.webdriver.common.action_chains import ActionChains  # noqa: E402
from selenium.webdriver.common.by import By  # noqa: E402

# The server under test: an optimised build when given (its frame times are
# what the latency goal is about), else the one the other tests use.
BIN = os.environ.get("VOLSHADE_SERVE_BIN") or os.environ.get("VOLSHADE_BIN", "volshade")
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
DRIVER = shutil.which("chromedriver")
if not (CHROMIUM and DRIVER):
    pytest.skip("chromium and chromedriver are not installed (.ci/run installs Debian's)", allow_module_level=True)


def _input():
    data = os.environ.get("VOLSHADE_DATA")
    ct = Path(data or "/nonexistent") / "ct-head" / "ct-head.nhdr"
    if ct.exists():
        return [str(ct), "--assume-orientation", "RAS"]
    return ["phantom:size=128"]


@pytest.fixture(scope="module")
def server():
    p = subprocess.Popen([BIN, "serve", *_input(), "--port", "0", "--threads", "2"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = p.stdout.readline().strip()
    assert line.startswith("volshade serve: http://127.0.0.1:"), (line, p.stderr.read() if p.poll() is not None else "")
    url = line.split(": ", 1)[1]
    yield p, url
    p.send_signal(signal.SIGINT)
    p.wait(timeout=20)
    assert p.returncode in (0, 130), p.returncode


def _browser(downloads):
    o = Options()
    o.binary_location = CHROMIUM
    for a in ["--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--window-size=1100,800"]:
        o.add_argument(a)
    o.add_experimental_option("prefs", {"download.default_directory": str(downloads), "download.prompt_for_download": False})
    d = webdriver.Chrome(service=Service(DRIVER), options=o)
    d.execute_cdp_cmd("Page.setDownloadBehavior", {"behavior": "allow", "downloadPath": str(downloads)})
    return d


def _wait(driver, script, timeout=60.0):
    end = time.time() + timeout
    while time.time() < end:
        value = driver.execute_script(script)
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for: {script}")


def _rest_frame(driver, contains=""):
    """The newest exact (resting) frame's PNG and command, once its command contains `contains`."""
    _wait(driver, f"const m = window.volshadeStats.lastRestMeta; return !!(window.volshadeQuiet() && m.command.includes({contains!r}) && window.volshadeStats.lastRestPng);")
    b64 = driver.execute_script(
        "const b = new Uint8Array(window.volshadeStats.lastRestPng); let s = ''; for (const x of b) s += String.fromCharCode(x); return btoa(s);")
    return base64.b64decode(b64), driver.execute_script("return window.volshadeStats.lastRestMeta.command;")


def _render(command, tmp_path, name):
    words = shlex.split(command)
    assert words[0] == "volshade" and words[1] == "render" and words[-2:] == ["-o", "frame.png"], words
    out = tmp_path / name
    subprocess.run([BIN, *words[1:-1], str(out)], check=True, capture_output=True)
    return out.read_bytes()


def _rss_kb(pid):
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise AssertionError("no VmRSS")


def test_the_page_rotates_edits_the_transfer_function_and_its_screenshot_is_renders_bytes(server, tmp_path):
    process, url = server
    downloads = tmp_path / "downloads"
    downloads.mkdir()
    driver = _browser(downloads)
    try:
        driver.get(url)
        _rest_frame(driver)
        # Drag to rotate; the exact frame after. The drag's frames are full
        # size here (the page's default is half), so that the latency is
        # that of 512 x 512 frames.
        driver.execute_script("window.volshadeState.dragScale = 1;")
        img = driver.find_element(By.ID, "frame")
        chain = ActionChains(driver).click_and_hold(img)
        for _ in range(12):
            chain = chain.move_by_offset(6, 2).pause(0.03)
        chain.release().perform()
        png, command = _rest_frame(driver, "--rotate=")
        rotate = driver.execute_script("return window.volshadeState.rotate;")
        assert rotate[1] != 0 and rotate[0] != 0, rotate
        assert png == _render(command, tmp_path, "rotated.png")
        # (latency from the request to the frame shown, the frame's ms on
        # the server) of the frames while dragging.
        timed = [(t, ms) for t, ms, rest in driver.execute_script("return window.volshadeStats.timed;") if not rest]
        driver.execute_script("window.volshadeState.dragScale = 0.5;")
        # The transfer-function editor: composite, then drag the point at
        # grey 150 (opacity 0.4) upward. Offsets are from the canvas's centre.
        driver.find_element(By.ID, "blend").send_keys("composite")
        _rest_frame(driver, "--blend=composite")
        editor = driver.find_element(By.ID, "editor")
        x = 150 / 255 * 300 - 150
        y = 130 - 0.4 * 130 - 65
        ActionChains(driver).move_to_element_with_offset(editor, x, y).click_and_hold().move_by_offset(0, -20).pause(0.1).move_by_offset(0, -20).release().perform()
        png, command = _rest_frame(driver, "--opacity=")
        points = driver.execute_script("return window.volshadeState.opacity;")
        assert any(abs(v - 150) < 3 and a > 0.6 for v, a in points), points
        # The screenshot button downloads the frame; the command beside it writes the same bytes.
        driver.find_element(By.ID, "screenshot").click()
        deadline = time.time() + 20
        while not list(downloads.glob("*.png")) and time.time() < deadline:
            time.sleep(0.1)
        saved = list(downloads.glob("*.png"))
        assert saved, "the screenshot was not downloaded"
        shown = driver.find_element(By.ID, "command").get_attribute("value")
        assert saved[0].read_bytes() == png == _render(shown, tmp_path, "editor.png")
        latency = sorted(t for t, _ in timed)[len(timed) // 2]
        frame = sorted(ms for _, ms in timed)[len(timed) // 2]
        print(f"\ndrag to frame: median {latency:.1f} ms over {len(timed)} frames; a frame takes {frame:.1f} ms "
              f"on the server (median); the goal is at most 2 frames + 20 ms = {2 * frame + 20:.1f} ms")
        # A drag's request waits for the frame rendering when it came, then
        # renders: two frame times, and the transfer and PNG decoding.
        assert latency <= 2 * frame + 20, (latency, frame)
    finally:
        driver.quit()


def test_tokens_and_oversized_messages_are_refused_and_four_tabs_get_their_own_frames(server, tmp_path):
    process, url = server
    base = url.split("?")[0]
    for bad in [base, base + "?token=0123", url[:-1] + ("0" if url[-1] != "0" else "1"), base + "info", base + "ws"]:
        with pytest.raises(urllib.error.HTTPError) as e:
            urllib.request.urlopen(bad, timeout=10)
        assert e.value.code == 403, bad
    assert urllib.request.urlopen(url, timeout=10).status == 200
    driver = _browser(tmp_path)
    try:
        driver.get(url)
        _rest_frame(driver)
        # A WebSocket without the right token never opens.
        opened = driver.execute_async_script("""
            const done = arguments[arguments.length - 1];
            const ws = new WebSocket(`ws://${location.host}/ws?token=wrong`);
            ws.onopen = () => done('opened'); ws.onerror = () => done('refused'); ws.onclose = () => done('refused');""")
        assert opened == "refused"
        # A 10 MB message closes that connection, and the page's own goes on.
        closed = driver.execute_async_script("""
            const done = arguments[arguments.length - 1];
            const token = new URLSearchParams(location.search).get('token');
            const ws = new WebSocket(`ws://${location.host}/ws?token=${token}`);
            ws.onopen = () => ws.send('x'.repeat(10 * 1000 * 1000));
            ws.onclose = (e) => done('closed ' + e.code);""")
        assert closed.startswith("closed"), closed
        # So do a message that is not the page's JSON, and a flag the page does not set.
        for message in ["not json", '{"id": 1, "flags": [["raw-dims", "1,1,1"]]}']:
            closed = driver.execute_async_script("""
                const done = arguments[arguments.length - 1];
                const token = new URLSearchParams(location.search).get('token');
                const ws = new WebSocket(`ws://${location.host}/ws?token=${token}`);
                ws.onopen = () => ws.send(arguments[0]);
                ws.onmessage = () => done('answered');
                ws.onclose = () => done('closed');""", message)
            assert closed == "closed", message
        # More than 250 requests in a second close the connection too.
        closed = driver.execute_async_script("""
            const done = arguments[arguments.length - 1];
            const token = new URLSearchParams(location.search).get('token');
            const ws = new WebSocket(`ws://${location.host}/ws?token=${token}`);
            ws.onopen = () => { for (let i = 0; i < 400; i++) ws.send(JSON.stringify({id: i, flags: [['size', '16x16']]})); };
            ws.onclose = () => done('closed');
            setTimeout(() => done('open'), 20000);""")
        assert closed == "closed"
        driver.execute_script("window.volshadeState.rotate = [3, 4, 0]; window.volshadeRequest(true);")
        _rest_frame(driver, "--rotate=3,4,0")
        # Four tabs, each its own view.
        frames = []
        handles = [driver.current_window_handle]
        for _ in range(3):
            driver.switch_to.new_window("tab")
            driver.get(url)
            handles.append(driver.current_window_handle)
        for k, h in enumerate(handles):
            driver.switch_to.window(h)
            _rest_frame(driver)
            driver.execute_script(f"window.volshadeState.rotate = [{15 * k}, {40 * k + 5}, 0]; window.volshadeRequest(true);")
        for k, h in enumerate(handles):
            driver.switch_to.window(h)
            png, command = _rest_frame(driver, f"--rotate={15 * k},{40 * k + 5},0")
            assert png == _render(command, tmp_path, f"tab{k}.png"), k
            frames.append(png)
        assert len(set(frames)) == 4
        # The server's memory over 1,000 frames, one after another.
        driver.switch_to.window(handles[0])
        count = lambda: driver.execute_script("return window.volshadeStats.frames;")  # noqa: E731
        run = """
            const done = arguments[arguments.length - 1], n = arguments[0];
            const s = window.volshadeStats, start = s.frames;
            let k = 0;
            const step = () => {
              if (s.frames - start >= n) return done(s.frames - start);
              window.volshadeState.rotate = [0, (k++ * 7) % 360, 0];
              window.volshadeRequest(false);
              const want = s.frames + 1;
              const wait = () => (s.frames >= want ? step() : setTimeout(wait, 1));
              wait();
            };
            step();"""
        driver.set_script_timeout(600)
        driver.execute_script("window.volshadeState.size = [192, 192];")
        assert driver.execute_async_script(run, 100) == 100
        before = _rss_kb(process.pid)
        assert driver.execute_async_script(run, 900) == 900
        after = _rss_kb(process.pid)
        print(f"\nserver RSS after 100 frames {before / 1024:.1f} MiB, after 1,000 {after / 1024:.1f} MiB")
        assert after - before < 32 * 1024, (before, after)
        assert count() >= 1000
    finally:
        driver.quit()
