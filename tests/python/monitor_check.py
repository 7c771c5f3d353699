"""Drives the live monitor's page in a real headless Chromium over WebDriver (Debian's
chromium and chromedriver; selenium downloads nothing when given the driver's path).

    monitor_check.py flight URL [--screenshot FILE]
        the page of a running flight: the track grows and the status updates; NEUTRAL is
        accepted, the page shows it in force and, with the adapter, the device's answer
        (motor not armed); Resume re-arms; then the page is closed mid-flight.
    monitor_check.py refused URL
        a page without the token: NEUTRAL is refused and the page says so.

Prints one JSON object of what it saw; exits 1 with a message when something did not
happen within its bound (every wait is bounded, none is a fixed sleep).
"""

import argparse
import json
import sys

from selenium import webdriver
from selenium.common.exceptions import TimeoutException
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.by import By
from selenium.webdriver.support.ui import WebDriverWait

BOUND_S = 15


def browser():
    options = webdriver.ChromeOptions()
    options.binary_location = "/usr/bin/chromium"
    for arg in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage",
                "--disable-gpu", "--window-size=1280,900"):
        options.add_argument(arg)
    return webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=options)


def text(driver, element_id):
    return driver.find_element(By.ID, element_id).text


def wait(driver, what, condition):
    try:
        return WebDriverWait(driver, BOUND_S, poll_frequency=0.05).until(lambda d: condition(d))
    except TimeoutException:
        state = driver.execute_script("return JSON.stringify(window.monitor && window.monitor.state)")
        sys.exit(f"timed out after {BOUND_S} s waiting for: {what}\nlast state: {state}")


def js(driver, expression):
    return driver.execute_script(f"return {expression};")


def flight(url, screenshot, start_after):
    driver = browser()
    seen = {}
    try:
        driver.get(url)
        wait(driver, "the first updates", lambda d: js(d, "window.monitor.updates") >= 3)
        if start_after:
            global BOUND_S
            BOUND_S += start_after
            wait(driver, f"t >= {start_after} s", lambda d: js(d, "window.monitor.state.t") >= start_after)
        wait(driver, "a track", lambda d: js(d, "window.monitor.track.length") > 5)
        first_track = js(driver, "window.monitor.track.length")
        first_end = js(driver, "window.monitor.track[window.monitor.track.length - 1][0]")
        first_time = text(driver, "t")
        wait(driver, "the track to reach 0.6 s further",
             lambda d: js(d, "window.monitor.track[window.monitor.track.length - 1][0]") >= first_end + 0.6)
        wait(driver, "the time text to change", lambda d: text(d, "t") != first_time)
        # [points, newest point's time] before and after; the track holds the last 10 s.
        seen["track_grew"] = [[first_track, first_end],
                              [js(driver, "window.monitor.track.length"),
                               js(driver, "window.monitor.track[window.monitor.track.length - 1][0]")]]
        seen["track_span"] = js(driver, "window.monitor.track[window.monitor.track.length - 1][0]"
                                        " - window.monitor.track[0][0]")
        seen["time_text"] = [first_time, text(driver, "t")]
        seen["adapter"] = js(driver, "window.monitor.setup.adapter")
        seen["link_before"] = text(driver, "link")
        seen["armed_before"] = text(driver, "armed")

        driver.find_element(By.ID, "neutral").click()
        wait(driver, "neutral in force on the page",
             lambda d: "NEUTRAL" in text(d, "control-state"))
        if seen["adapter"]:
            # Disarmed at once, the applied command at neutral through the device's slew
            # limiter (within 0.1 s from full deflection).
            wait(driver, "the device's answer: motor not armed, at neutral",
                 lambda d: text(d, "armed") == "no" and text(d, "u_applied") == "0.000")
        seen["neutral_state"] = text(driver, "control-state")
        seen["neutral_holder"] = text(driver, "control-holder")
        seen["armed_in_neutral"] = text(driver, "armed")
        seen["u_applied_in_neutral"] = text(driver, "u_applied")
        seen["u_in_neutral"] = text(driver, "u")

        driver.find_element(By.ID, "resume").click()
        wait(driver, "resume in force on the page",
             lambda d: text(d, "control-state") == "steering: controller")
        if seen["adapter"]:
            wait(driver, "the device re-armed", lambda d: text(d, "armed") == "yes")
        seen["resumed_holder"] = text(driver, "control-holder")
        seen["armed_after"] = text(driver, "armed")
        if screenshot:
            # An exact viewport, whatever the window manager of headless mode gives.
            driver.execute_cdp_cmd("Emulation.setDeviceMetricsOverride", {
                "width": 1200, "height": 720, "deviceScaleFactor": 1, "mobile": False})
            updates = js(driver, "window.monitor.updates")
            wait(driver, "two more updates", lambda d: js(d, "window.monitor.updates") >= updates + 2)
            driver.save_screenshot(screenshot)
        seen["updates"] = js(driver, "window.monitor.updates")
    finally:
        # Closing the page mid-flight.
        driver.quit()
    print(json.dumps(seen))


def refused(url):
    driver = browser()
    seen = {}
    try:
        driver.get(url)
        wait(driver, "the first update", lambda d: js(d, "window.monitor.updates") >= 1)
        seen["token_field_shown"] = driver.find_element(By.ID, "token-row").is_displayed()
        driver.find_element(By.ID, "neutral").click()
        wait(driver, "the refusal on the page", lambda d: "REFUSED" in text(d, "control-msg"))
        seen["message"] = text(driver, "control-msg")
        seen["state"] = text(driver, "control-state")
    finally:
        driver.quit()
    print(json.dumps(seen))


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("mode", choices=["flight", "refused"])
    parser.add_argument("url")
    parser.add_argument("--screenshot")
    parser.add_argument("--start-after", type=float, default=0.0,
                        help="simulated seconds to wait before the checks (for a screenshot)")
    args = parser.parse_args()
    if args.mode == "flight":
        flight(args.url, args.screenshot, args.start_after)
    else:
        refused(args.url)


if __name__ == "__main__":
    main()
