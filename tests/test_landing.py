"""Landing is confirmed, not assumed: TelloController's landing machine against FakeTello (the real djitellopy
through TelloLink, everything on 127.0.0.1), with replies lost, answered ``error`` and the link gone."""

from __future__ import annotations

import logging
import time
from dataclasses import replace

import pytest
from _tello import assert_no_thread_left, fake_config, require_djitellopy, wait_until

from fastobstacle.runtime.fake_tello.config import Faults
from fastobstacle.runtime.fake_tello.server import FakeTello
from fastobstacle.runtime.tello.controller import LandingConfig, TelloController
from fastobstacle.runtime.tello.link import TelloLink, TelloLinkConfig

require_djitellopy()

#: Short landing numbers for the tests (the defaults: 10 s in all, 5 s a try, back-off 0.5 s doubling to 2 s).
LANDING = LandingConfig(timeout_s=3.0, attempt_timeout_s=1, backoff_s=0.2, max_backoff_s=0.4)
SLACK_S = 1.0   # scheduling slack on a shared 2-core machine


@pytest.fixture(autouse=True)
def _threads_end():
    yield
    assert_no_thread_left()


@pytest.fixture
def flying():
    """FakeTello hovering at 0.9 m, a TelloLink to it and a TelloController with the short landing numbers."""
    fake = FakeTello(fake_config()).start()
    cfg = fake.config
    link = TelloLink(TelloLinkConfig(host="127.0.0.1", command_port=fake.command_port, state_port=cfg.state_port,
                                     video_port=cfg.video_port)).connect()
    link.takeoff()
    ctl = TelloController(link, LANDING)
    for _ in range(3):
        ctl.send_rc(0, 0, 0, 0)
    assert wait_until(lambda: fake.counters.rc_accepted == 3, 2.0)   # all arrived before the test's t0
    try:
        yield fake, link, ctl
    finally:
        ctl.join(LANDING.timeout_s + 2)
        fake.set_faults(Faults())
        link.close()
        fake.stop()


def sent_after(fake: FakeTello, t: float, word: str) -> list[float]:
    return [ts for ts, line in list(fake.received) if ts >= t and line.split(" ", 1)[0] == word]


def test_replies_lost_after_land_the_height_confirms_it(flying):
    fake, link, ctl = flying
    fake.set_faults(drop_replies_to=("land",))
    t0 = time.monotonic()
    ctl.land()
    assert ctl.landing_status() == "landing"
    ctl.send_rc(0, 50, 0, 0)                                     # refused while landing
    assert wait_until(lambda: ctl.landing_status() == "landed", LANDING.timeout_s + SLACK_S)
    report = ctl.landing_report()
    assert report.confirmed_by == "height" and report.attempts >= 1
    assert fake.kinematics().mode == "landed" and fake.counters.replies_dropped >= 1
    assert not link.tello.is_flying                              # close() will not send land again
    assert ctl.rc_refused == 1 and not sent_after(fake, t0, "rc")


def test_error_replies_are_retried_with_back_off_then_confirmed(flying, caplog):
    fake, link, ctl = flying
    fake.set_faults(error_replies_to=("land",))
    t0 = time.monotonic()
    with caplog.at_level(logging.WARNING, logger="fastobstacle.runtime.tello.controller"):
        ctl.land()
        assert wait_until(lambda: len(sent_after(fake, t0, "land")) >= 3, LANDING.timeout_s)
        fake.set_faults(Faults())                                # the drone accepts the next try
        assert wait_until(lambda: ctl.landing_status() == "landed", LANDING.timeout_s + SLACK_S)
    lands = sent_after(fake, t0, "land")
    gaps = [b - a for a, b in zip(lands, lands[1:])]
    assert gaps[0] >= LANDING.backoff_s - 0.02 and gaps[1] >= 2 * LANDING.backoff_s - 0.02   # backing off
    assert time.monotonic() - t0 <= LANDING.timeout_s + SLACK_S
    assert ctl.landing_report().replies[0] == "error"
    assert "answered 'error'" in caplog.text
    assert not sent_after(fake, t0, "rc")


def test_error_replies_throughout_end_unconfirmed_within_the_stated_time(flying, caplog):
    fake, link, ctl = flying
    fake.set_faults(error_replies_to=("land",))
    t0 = time.monotonic()
    with caplog.at_level(logging.ERROR, logger="fastobstacle.runtime.tello.controller"):
        ctl.land()
        assert wait_until(lambda: ctl.landing_status() == "land_unconfirmed", LANDING.timeout_s + SLACK_S)
    t_end = time.monotonic()
    assert t_end - t0 <= LANDING.timeout_s + LANDING.poll_s + SLACK_S
    assert t_end - t0 >= LANDING.timeout_s - 0.1                  # it kept trying until the stated time
    assert "NOT confirmed" in caplog.text and any(r.levelno == logging.ERROR for r in caplog.records)
    report = ctl.landing_report()
    assert report.attempts >= 3 and all(r == "error" for r in report.replies)
    n = len(sent_after(fake, t0, "land"))
    time.sleep(0.6)
    assert len(sent_after(fake, t0, "land")) == n                 # nothing more is sent …
    assert not sent_after(fake, t0, "rc") and not sent_after(fake, t0, "command")   # … not even a keep-alive
    assert fake.kinematics().mode == "flying"


def test_link_lost_while_landing_is_unconfirmed_no_rc_follows_and_the_drone_lands_by_itself(flying):
    fake, link, ctl = flying
    fake.config = replace(fake.config, auto_land_s=1.5)
    fake.set_faults(link_down=True)
    t0 = time.monotonic()
    ctl.land()
    assert wait_until(lambda: ctl.landing_status() == "land_unconfirmed", LANDING.timeout_s + SLACK_S)
    assert time.monotonic() - t0 <= LANDING.timeout_s + LANDING.poll_s + SLACK_S
    assert all(r.startswith("timeout") for r in ctl.landing_report().replies)
    for _ in range(3):
        ctl.send_rc(0, 30, 0, 0)                                  # refused: the drone's auto-land must come
    assert sent_after(fake, t0, "land") and not sent_after(fake, t0, "rc")
    # Nothing of ours reaches it, so the drone lands by itself after its auto_land_s.
    assert wait_until(lambda: fake.kinematics().mode == "landed", 3.0) and fake.counters.auto_landings == 1
    fake.set_faults(link_down=False)                              # the link comes back: the height tells
    assert wait_until(lambda: ctl.landing_status() == "landed", 2.0)
    assert ctl.landing_report().confirmed_by == "height"


def test_after_a_takeoff_the_next_land_starts_the_machine_again(flying):
    fake, link, ctl = flying
    ctl.land()
    assert wait_until(lambda: ctl.landing_status() == "landed", LANDING.timeout_s + SLACK_S)
    ctl.land()                                                    # landed: nothing more to do
    assert ctl.lands == 1
    ctl.takeoff()
    assert ctl.landing_status() == "idle" and fake.kinematics().mode == "flying"
    ctl.send_rc(0, 0, 0, 0)                                       # flying again: rc goes out again
    assert wait_until(lambda: fake.counters.rc_accepted == 4, 2.0)
    ctl.land()
    assert ctl.lands == 2 and wait_until(lambda: ctl.landing_status() == "landed", LANDING.timeout_s + SLACK_S)


def test_landing_config_validates():
    with pytest.raises(TypeError, match="attempt_timeout_s"):
        LandingConfig(attempt_timeout_s=1.5)
    with pytest.raises(Exception, match="timeout_s"):
        LandingConfig(timeout_s=0)
    with pytest.raises(TypeError, match="drop_replies_to"):
        Faults(drop_replies_to="land")
