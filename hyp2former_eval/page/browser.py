"""A results page opened in a real browser: Debian's Chromium driven through Debian's ChromeDriver
with Selenium (its test in ``tests/test_results_page.py`` and its timing in
``benchmarks/bench_results_page.py``). Not imported by the page itself."""

from __future__ import annotations

from pathlib import Path

__all__ = ["CHROMEDRIVER", "CHROMIUM", "BrowserMissing", "headless_chromium"]

CHROMIUM, CHROMEDRIVER = Path("/usr/bin/chromium"), Path("/usr/bin/chromedriver")
# Chromium as root on a machine without a screen or network: no sandbox, no GPU, no background connections.
FLAGS = ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--window-size=1400,1000", "--allow-file-access-from-files")


class BrowserMissing(RuntimeError):
    """What is missing to drive the browser (its message lists it)."""


def headless_chromium():
    """A Selenium driver of headless Chromium.

    Raises:
        BrowserMissing: Chromium, ChromeDriver or the selenium package is not installed.
    """
    missing = [str(p) for p in (CHROMIUM, CHROMEDRIVER) if not p.is_file()]
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        missing.append("the selenium package")
    if missing:
        raise BrowserMissing(", ".join(missing))
    opts = webdriver.ChromeOptions()
    opts.binary_location = str(CHROMIUM)
    for flag in FLAGS:
        opts.add_argument(flag)
    return webdriver.Chrome(service=Service(executable_path=str(CHROMEDRIVER)), options=opts)
