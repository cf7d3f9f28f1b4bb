"""The HistData download protocol against a local HTTP server, and offline failure."""

from __future__ import annotations

import io
import socket
import threading
import zipfile
from collections.abc import Iterator
from contextlib import contextmanager
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import parse_qs

import pytest

from fxdelay.cli.main import main
from fxdelay.common.errors import DownloadError
from fxdelay.data import load_bars
from fxdelay.data.download import download, form_fields, parse_years

TOKEN = "0123456789abcdef0123456789abcdef"

PAGE = """<html><body>
<form id="file_down" name="file_down" target="_self" action="get.php" method="post">
<input type="hidden" name="tk" id="tk" value="{tk}" />
<input type="hidden" name="date" id="date" value="{year}" />
<input type="hidden" name="datemonth" id="datemonth" value="{year}" />
<input type="hidden" name="platform" id="platform" value="ASCII" />
<input type="hidden" name="timeframe" id="timeframe" value="M1" />
<input type="hidden" name="fxpair" id="fxpair" value="EURUSD" />
</form><a id="a_file" href="javascript:return true;">HISTDATA_COM_ASCII_EURUSD_M1{year}.zip</a>
</body></html>"""


@pytest.fixture(scope="module")
def zip_2019(eurusd_raw: Path) -> bytes:
    """A real-format HistData zip: the first 3000 rows of the real 2019 CSV and its report."""
    with zipfile.ZipFile(
        eurusd_raw / "shengsheng555__FFML/HISTDATA_COM_ASCII_EURUSD_M12019.zip"
    ) as zf:
        with zf.open("DAT_ASCII_EURUSD_M1_2019.csv") as fh:
            head = b"".join(next(fh) for _ in range(3000))
        report = zf.read("DAT_ASCII_EURUSD_M1_2019.txt")
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as out:
        out.writestr("DAT_ASCII_EURUSD_M1_2019.csv", head)
        out.writestr("DAT_ASCII_EURUSD_M1_2019.txt", report)
    return buf.getvalue()


@pytest.fixture
def server(zip_2019: bytes):
    log: list[tuple[str, str, dict]] = []

    class Handler(BaseHTTPRequestHandler):
        def log_message(self, *args) -> None:  # quiet
            pass

        def do_GET(self) -> None:
            log.append(("GET", self.path, {}))
            prefix = "/download-free-forex-historical-data/?/ascii/1-minute-bar-quotes/eurusd/"
            if not self.path.startswith(prefix):
                self.send_error(404)
                return
            body = PAGE.format(tk=TOKEN, year=self.path[len(prefix) :]).encode()
            self.send_response(200)
            self.send_header("Content-Type", "text/html")
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

        def do_POST(self) -> None:
            n = int(self.headers.get("Content-Length", 0))
            form = {k: v[0] for k, v in parse_qs(self.rfile.read(n).decode()).items()}
            log.append(("POST", self.path, {**form, "referer": self.headers.get("Referer", "")}))
            ok = (
                self.path == "/get.php"
                and form.get("tk") == TOKEN
                and form.get("date") == "2019"
                and "1-minute-bar-quotes/eurusd/2019" in self.headers.get("Referer", "")
            )
            body = zip_2019 if ok else b"<html>no</html>"
            self.send_response(200)
            self.send_header("Content-Type", "application/zip" if ok else "text/html")
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

    with serving(Handler) as httpd:
        yield f"http://127.0.0.1:{httpd.server_address[1]}", log


@contextmanager
def serving(handler) -> Iterator[ThreadingHTTPServer]:
    """A local HTTP server on a free port, answering with ``handler`` in a thread until
    the block ends (shared with the Dukascopy download tests)."""
    httpd = ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=httpd.serve_forever, daemon=True).start()
    try:
        yield httpd
    finally:
        httpd.shutdown()
        httpd.server_close()


def closed_port() -> int:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def test_form_fields_and_years() -> None:
    f = form_fields(PAGE.format(tk=TOKEN, year=2019))
    assert f == {
        "tk": TOKEN,
        "date": "2019",
        "datemonth": "2019",
        "platform": "ASCII",
        "timeframe": "M1",
        "fxpair": "EURUSD",
    }
    assert parse_years("2016-2019") == [2016, 2017, 2018, 2019]
    assert parse_years("2016,2018") == [2016, 2018]
    with pytest.raises(DownloadError):
        parse_years("2019-2016")


def test_download_via_local_server(server, tmp_path: Path) -> None:
    url, log = server
    r = download("EURUSD", years=2019, data_dir=tmp_path, base_url=url)
    assert r.bars_added == 3000
    assert [m for m, _, _ in log] == ["GET", "POST"]
    assert log[1][2]["fxpair"] == "EURUSD" and log[1][2]["platform"] == "ASCII"
    df = load_bars(years=2019, data_dir=tmp_path)
    assert len(df) == 3000 and str(df["source"].iloc[0]).startswith(
        "HISTDATA_COM_ASCII_EURUSD_M12019.zip"
    )
    assert (tmp_path / "downloads" / "HISTDATA_COM_ASCII_EURUSD_M12019.zip").is_file()
    # the cached zip is reused: no new request, nothing changes
    r2 = download("EURUSD", years="2019", data_dir=tmp_path, base_url=url)
    assert len(log) == 2 and r2.bars_added == 0


def test_download_cli(server, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    url, _ = server
    rc = main(
        ["data", "download", "--years", "2019", "--base-url", url, "--data-dir", str(tmp_path)]
    )
    assert rc == 0
    assert "3000 new bar(s)" in capsys.readouterr().out


def test_server_answering_no_zip(server, tmp_path: Path) -> None:
    url, _ = server
    with pytest.raises(DownloadError, match="not a zip"):
        download("EURUSD", years=2018, data_dir=tmp_path, base_url=url)
    assert not (tmp_path / "bars").exists()


def test_offline_is_one_clear_sentence(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    url = f"http://127.0.0.1:{closed_port()}"
    with pytest.raises(DownloadError, match="cannot reach 127.0.0.1"):
        download("EURUSD", years=2019, data_dir=tmp_path, base_url=url, timeout=5)
    rc = main(
        ["data", "download", "--years", "2019", "--base-url", url, "--data-dir", str(tmp_path)]
    )
    assert rc == 2
    err = capsys.readouterr().err.strip()
    assert (
        err.startswith("fxdelay: error: cannot reach")
        and "\n" not in err
        and "Traceback" not in err
    )
