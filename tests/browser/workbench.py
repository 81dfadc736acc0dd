"""End to end in a real headless Chromium (Debian's package, driven by Playwright for
Python): design a signal, upload the thesis sets, train a NARX-SP and a hybrid while the
curve moves, compare both free-run on a 100k-sample record, download a model and load it
with the CLI. Prints the figures the issue asks for and leaves a screenshot of every page.

Usage: python3 tests/browser/workbench.py [BINARY] [SCREENSHOT_DIR]
"""

import json
import os
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

from playwright.sync_api import expect, sync_playwright

ROOT = Path(__file__).resolve().parents[2]
BINARY = (Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "target/release/gimbal-sysid").resolve()
SHOTS = Path(sys.argv[2]) if len(sys.argv) > 2 else ROOT / "target/workbench-screenshots"
CHROMIUM = os.environ.get("CHROMIUM", "/usr/bin/chromium")


def cli(*args, cwd):
    return subprocess.run([str(BINARY), *args], cwd=cwd, check=True, capture_output=True, text=True).stdout


def main():
    SHOTS.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix="workbench-e2e-"))
    cli("datasets", "--out", "sets", cwd=work)
    # A 100k-sample record (40 s at 2500 Hz) for the overlay's pan and zoom.
    cli("signal", "design", "--plant", "twin", "--max-angle", "50%", "--band", "0.25:50",
        "--duration", "40", "-o", "long_u.csv", cwd=work)
    cli("plant", "simulate", "--input", "long_u.csv", "-o", "long.csv", cwd=work)
    server = subprocess.Popen([str(BINARY), "serve", "--listen", "127.0.0.1:0", "--port-file", "port.txt",
                               "--workspace", "ws"], cwd=work, stderr=subprocess.DEVNULL)
    try:
        for _ in range(200):
            if (work / "port.txt").exists() and (work / "port.txt").read_text().strip():
                break
            time.sleep(0.05)
        base = f"http://127.0.0.1:{(work / 'port.txt').read_text().strip()}"
        run(base, work)
    finally:
        server.kill()
        server.wait()


def run(base, work):
    figures = {}
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        page = browser.new_page(viewport={"width": 1300, "height": 900}, accept_downloads=True)
        errors = []
        page.on("pageerror", lambda e: errors.append(str(e)))

        # Page load, from the request to the load event, measured by the browser.
        page.goto(base + "/#signals")
        page.wait_for_load_state("load")
        figures["page_load_ms"] = page.evaluate(
            "() => { const t = performance.getEntriesByType('navigation')[0]; return t.loadEventEnd - t.startTime; }")

        # Signals: a kind, its parameters, the preview, saved to the workspace.
        page.select_option("#signal-kind", "random-steps")
        page.fill("[data-name=duration]", "8")
        page.fill("[data-name=amplitude]", "0.3")
        expect(page.locator("#signal-message")).to_contain_text("20000 samples")
        expect(page.locator("#signal-time canvas")).to_have_count(1)
        page.fill("#signal-name", "steps.csv")
        page.click("#signal-form button[type=submit]")
        expect(page.locator("#signal-message")).to_contain_text("saved steps.csv")
        # signal design: 8 s in 0.25-50 Hz within half the stop angle, predicted on the twin.
        page.select_option("#signal-kind", "design")
        expect(page.locator("[data-flag='--max-angle']")).to_have_value("50%")
        page.fill("#signal-name", "designed.csv")
        page.click("#signal-form button[type=submit]")
        expect(page.locator("#signal-message")).to_contain_text("saved designed.csv", timeout=30000)
        expect(page.locator("#signal-message")).to_contain_text("% of the stop angle")
        page.screenshot(path=str(SHOTS / "signals.png"), full_page=True)

        # Experiment: the signal on the virtual gimbal in real time, the record streaming in,
        # aborted; then in fast pace with the guard, recorded whole.
        page.click("nav a[data-page=experiment]")
        # 0.3 V steps drive the twin towards its stops: without a guard the device itself
        # aborts at its angle limit and ramps down; what arrived is kept as partial.
        page.select_option("#experiment-input", "steps.csv")
        page.select_option("#experiment-pace", "fast")
        page.select_option("#experiment-guard", "")
        page.fill("#experiment-output", "stops.csv")
        page.click("#experiment-form button[type=submit]")
        first = page.locator("#experiments .job").first
        expect(first.locator(".state")).to_contain_text("ANGLE", timeout=20000)
        expect(first.locator(".state")).to_contain_text("stops.partial.run1.csv")
        # The guard refuses it before anything plays.
        page.select_option("#experiment-guard", "twin")
        page.click("#experiment-check")
        expect(page.locator("#experiment-safety")).to_have_attribute("data-safe", "false")
        page.click("#experiment-form button[type=submit]")
        expect(page.locator("#experiments .job").first.locator(".state")).to_contain_text("guard", timeout=20000)
        # The designed signal in real time: it streams in live, then abort stops it.
        page.select_option("#experiment-input", "designed.csv")
        page.select_option("#experiment-pace", "realtime")
        page.fill("#experiment-output", "aborted.csv")
        page.click("#experiment-form button[type=submit]")
        expect(page.locator("#experiment-safety")).to_contain_text("peak |u|")
        run = page.locator("#experiments .job").first
        page.wait_for_function("() => Number(document.querySelector('#experiments .job')?.dataset.samples || 0) > 2500", timeout=20000)
        s0 = int(run.get_attribute("data-samples"))
        time.sleep(0.5)
        s1 = int(run.get_attribute("data-samples"))
        figures["live_samples_per_s"] = (s1 - s0) / 0.5
        run.locator("button", has_text="abort").click(timeout=5000)
        expect(run.locator(".state")).to_contain_text("HOST_ABORT", timeout=20000)
        expect(run.locator(".state")).to_contain_text("aborted.partial.run1.csv")
        page.screenshot(path=str(SHOTS / "experiment-aborted.png"), full_page=True)
        page.select_option("#experiment-pace", "fast")
        page.fill("#experiment-output", "run.csv")
        page.click("#experiment-check")
        expect(page.locator("#experiment-safety")).to_contain_text("guard twin")
        page.click("#experiment-form button[type=submit]")
        expect(page.locator("#experiments .job").first.locator(".state")).to_contain_text("recorded run.csv", timeout=30000)
        page.screenshot(path=str(SHOTS / "experiment.png"), full_page=True)

        # Data: upload the thesis sets and the long record; a bad file shows its message.
        page.click("nav a[data-page=data]")
        for name in ["random.csv", "sine5.csv"]:
            page.set_input_files("#data-upload", str(work / "sets" / name))
            expect(page.locator("#data-message")).to_contain_text(f"uploaded {name}")
        page.set_input_files("#data-upload", str(work / "long.csv"))
        expect(page.locator("#data-message")).to_contain_text("100000 samples")
        bad = work / "broken.csv"
        bad.write_text("t,u,y\n0,0,0\n0.0004,oops,1\n")
        page.set_input_files("#data-upload", str(bad))
        expect(page.locator("#data-message")).to_contain_text("line 3")
        page.locator("#data-files tr", has_text="sine5.csv").locator("button", has_text="view").click()
        expect(page.locator("#data-notes")).to_contain_text("3500 samples")
        # Channels and a range, with the command line's checks and messages.
        page.fill("#data-range", "100:1100")
        page.click("#data-channels button[type=submit]")
        expect(page.locator("#data-notes")).to_contain_text("1000 samples")
        page.fill("#data-outputs", "nope")
        page.click("#data-channels button[type=submit]")
        expect(page.locator("#data-notes")).to_contain_text("no column named `nope`")
        page.fill("#data-outputs", "y_true")
        page.click("#data-channels button[type=submit]")
        expect(page.locator("#data-notes")).to_contain_text("1000 samples")
        page.screenshot(path=str(SHOTS / "data.png"), full_page=True)

        # Train: a NARX-SP, then a hybrid; the curve moves while they run.
        page.click("nav a[data-page=train]")
        page.select_option("#train-data", "random.csv")

        def train(model, structure, flags):
            page.fill("#train-model", model)
            page.select_option("[data-flag='--structure']", structure)
            for flag, value in flags.items():
                page.fill(f"[data-flag='{flag}']", value)
            page.click("#train-form button[type=submit]")
            expect(page.locator("#train-message")).to_contain_text("started")
            for flag in flags:
                page.fill(f"[data-flag='{flag}']", "")

        # A long run to watch: the draw rate of its curve, then cancel it.
        train("watched.json", "narx-sp", {"--hidden": "8", "--epochs": "3000", "--trials": "1"})
        card = page.locator("#jobs .job").first
        page.wait_for_function("() => Number(document.querySelector('#jobs .job')?.dataset.draws || 0) > 2", timeout=30000)
        d0 = int(card.get_attribute("data-draws"))
        time.sleep(2.0)
        d1 = int(card.get_attribute("data-draws"))
        figures["curve_updates_per_s"] = (d1 - d0) / 2.0
        card.locator("button", has_text="cancel").click()
        expect(card.locator(".state")).to_contain_text("cancelled", timeout=30000)
        expect(card.locator(".report")).to_contain_text("cancelled")

        train("sp.json", "narx-sp", {"--hidden": "2", "--epochs": "100", "--trials": "2"})
        expect(page.locator("#jobs .job").first.locator(".state")).to_contain_text("done: sp.json", timeout=60000)
        train("hybrid.json", "hybrid", {"--hidden": "8", "--epochs": "30"})
        expect(page.locator("#jobs .job").first.locator(".state")).to_contain_text("done: hybrid.json", timeout=120000)
        expect(page.locator("#jobs .job").first.locator(".plot canvas")).to_have_count(1)
        page.screenshot(path=str(SHOTS / "train.png"), full_page=True)

        # Compare both free-run on the 100k-sample record; pan and zoom it.
        page.click("nav a[data-page=compare]")
        expect(page.locator("#compare-models option")).to_have_count(3)
        page.select_option("#compare-models", ["sp.json", "hybrid.json"])
        page.select_option("#compare-data", "long.csv")
        page.click("#compare-form button[type=submit]")
        expect(page.locator("#compare-message")).to_contain_text("100000 samples", timeout=120000)
        # Both claims per model: one-step and free-run.
        expect(page.locator("#compare-metrics tr")).to_have_count(5)
        figures["zoom_pan_ms_per_step"] = page.evaluate("""async () => {
            const over = document.querySelector('#compare-plot .u-over');
            const r = over.getBoundingClientRect();
            const frame = () => new Promise((ok) => requestAnimationFrame(() => ok()));
            await frame();
            const t0 = performance.now();
            const steps = 20;
            for (let i = 0; i < steps; i++) {
                over.dispatchEvent(new WheelEvent('wheel', { deltaY: i < 10 ? -100 : 100, clientX: r.x + r.width / 2, clientY: r.y + 20, bubbles: true, cancelable: true }));
                await frame();
            }
            return (performance.now() - t0) / steps;
        }""")
        # Bode against the data's estimate, residual tests and the stability verdict.
        page.select_option("#compare-data", "sine5.csv")
        page.click("#compare-analyse")
        expect(page.locator("#compare-validate tr")).to_have_count(3, timeout=60000)
        expect(page.locator("#compare-bode img")).to_have_count(1)
        expect(page.locator("#compare-validate")).to_contain_text("stable")
        page.screenshot(path=str(SHOTS / "compare.png"), full_page=True)

        # Study: the quick study with its progress, then its report in the page.
        page.click("nav a[data-page=study]")
        page.fill("#study-name", "quick")
        page.click("#study-form button[type=submit]")
        expect(page.locator("#study-progress")).to_have_attribute("data-state", "done", timeout=120000)
        expect(page.locator("#study-progress")).to_contain_text("trainings")
        expect(page.frame_locator("#study-report").locator("body")).to_contain_text("Recommendation", timeout=20000)
        page.screenshot(path=str(SHOTS / "study.png"), full_page=True)

        # Models: listed; one downloaded and loaded by the command line.
        page.click("nav a[data-page=models]")
        expect(page.locator("#models-list tr")).to_have_count(4)
        with page.expect_download() as download:
            page.locator("#models-list tr", has_text="hybrid.json").locator("a", has_text="download").click()
        target = work / "downloaded.json"
        download.value.save_as(str(target))
        said = cli("eval", "--model", str(target), "--data", "sets/sine5.csv", "--mode", "free-run",
                   "--rest-start", cwd=work)
        assert "scored samples" in said, said
        page.screenshot(path=str(SHOTS / "models.png"), full_page=True)

        with urllib.request.urlopen(base + "/api/memory") as r:
            memory = json.load(r)
        figures["finished_jobs"] = memory["jobs"]
        figures["server_rss_mb"] = memory["rss_kb"] / 1024
        assert not errors, errors
        browser.close()
    print(json.dumps(figures, indent=2))
    assert figures["page_load_ms"] < 1000, figures
    assert figures["curve_updates_per_s"] >= 5, figures
    assert 1500 < figures["live_samples_per_s"] < 3500, figures


if __name__ == "__main__":
    main()
