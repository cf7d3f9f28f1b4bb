"""`data download --source dukascopy` against a local HTTP server serving the real files."""

from __future__ import annotations

from functools import partial
from http.server import SimpleHTTPRequestHandler
from pathlib import Path

import pytest
from conftest import TICK_COUNT
from test_data_download import closed_port, serving

from fxdelay.cli.main import main
from fxdelay.common.errors import DownloadError
from fxdelay.data import load_ticks
from fxdelay.data.dukascopy_download import download_dukascopy, hour_paths


class _Quiet(SimpleHTTPRequestHandler):
    log: list[str] = []

    def log_message(self, *args) -> None:
        pass

    def do_GET(self) -> None:
        _Quiet.log.append(self.path)
        super().do_GET()


@pytest.fixture
def feed(eurusd_ticks: Path, tmp_path: Path):
    root = tmp_path / "feed" / "datafeed"
    root.mkdir(parents=True)
    (root / "EURUSD").symlink_to(eurusd_ticks / "EURUSD")  # the real .bi5 files, their layout
    _Quiet.log = []
    with serving(partial(_Quiet, directory=str(root.parent))) as srv:
        yield f"http://127.0.0.1:{srv.server_address[1]}/datafeed", srv


def test_hour_paths_use_zero_based_months() -> None:
    p = hour_paths("EURUSD", "2019-02-04", "2019-02-06")
    assert len(p) == 48 and p[10] == "EURUSD/2019/01/04/10h_ticks.bi5"
    with pytest.raises(DownloadError, match="not after"):
        hour_paths("EURUSD", "2019-02-06", "2019-02-04")


def test_download_caches_and_imports_the_two_days(feed, tmp_path: Path) -> None:
    url, srv = feed
    store = tmp_path / "store"
    r = download_dukascopy("EURUSD", "2019-02-04", "2019-02-06", data_dir=store, base_url=url)
    assert r.n_ticks_added == TICK_COUNT and len(_Quiet.log) == 48
    assert len(load_ticks(data_dir=store)) == TICK_COUNT
    srv.shutdown()  # the cache answers the second time: nothing is fetched
    r = download_dukascopy("EURUSD", "2019-02-04", "2019-02-06", data_dir=store, base_url=url)
    assert r.n_ticks_added == 0 and r.ticks_present == TICK_COUNT and len(_Quiet.log) == 48


def test_download_cli_and_offline(feed, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    url, _ = feed
    args = ["data", "download", "--source", "dukascopy", "--start", "2019-02-05"]
    store = ["--data-dir", str(tmp_path / "s")]
    assert main([*args, "--end", "2019-02-06", "--base-url", url, *store]) == 0
    assert "129,478 new tick(s)" in capsys.readouterr().out
    off = f"http://127.0.0.1:{closed_port()}/datafeed"
    assert main([*args, "--end", "2019-02-05 02:00", "--base-url", off, "--force", *store]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("fxdelay: error: cannot reach 127.0.0.1") and "\n" not in err
    assert main([*args, *store]) == 2  # no --end
    assert "--start and --end" in capsys.readouterr().err
