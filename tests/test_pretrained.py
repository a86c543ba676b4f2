"""DepthModel.from_pretrained against a model server on 127.0.0.1: downloaded once, verified, cached; a wrong
checksum, a missing file and an unknown name fail clearly and leave nothing behind. Nothing leaves loopback."""

from __future__ import annotations

import hashlib
import http.server
import threading

import numpy as np
import pytest

from _onnx_models import linear_depth_model
from fastobstacle.depth.model import DepthModel
from fastobstacle.depth.pretrained import PRETRAINED, PretrainedSpec, fetch
from fastobstacle.errors import ChecksumError, InvalidInputError, ModelDownloadError


@pytest.fixture()
def server(tmp_path):
    """An HTTP server on 127.0.0.1 (port chosen by the OS) serving tmp_path/www; counts the requests."""
    www = tmp_path / "www"
    www.mkdir()
    hits: list[str] = []

    class Handler(http.server.SimpleHTTPRequestHandler):
        def __init__(self, *a, **kw):
            super().__init__(*a, directory=str(www), **kw)

        def do_GET(self):
            hits.append(self.path)
            super().do_GET()

        def log_message(self, *a):
            pass

    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    try:
        yield www, f"http://127.0.0.1:{httpd.server_address[1]}", hits
    finally:
        httpd.shutdown()
        httpd.server_close()


def _registry(www, base, *, corrupt=False):
    linear_depth_model(www / "tiny.onnx", size=(48, 64), weights=(0.2, 0.3, 0.5), bias=0.5)
    digest = hashlib.sha256((www / "tiny.onnx").read_bytes()).hexdigest()
    if corrupt:
        digest = ("0" if digest[0] != "0" else "1") + digest[1:]
    return {"tiny": PretrainedSpec(url=f"{base}/tiny.onnx", sha256=digest, input_size=(48, 64), output="relative_inverse",
                                   mean=(0.5, 0.5, 0.5), std=(0.25, 0.25, 0.25), licence="test")}


def test_downloads_once_verifies_and_uses_the_registry_contract(server, tmp_path):
    www, base, hits = server
    reg = _registry(www, base)
    seen = []
    m = DepthModel.from_pretrained("tiny", registry=reg, cache=tmp_path / "cache", threads=1,
                                   progress=lambda done, total: seen.append((done, total)))
    assert hits == ["/tiny.onnx"] and seen[-1][0] == (www / "tiny.onnx").stat().st_size
    assert m.output == "relative_inverse" and not m.metric and m.input_size == (48, 64)
    assert np.allclose(m.mean, 0.5) and np.allclose(m.std, 0.25)
    d = m.predict(np.full((48, 64, 3), 128, np.uint8), color="rgb").depth
    assert d.shape == (24, 32) and np.isfinite(d).all()
    again = DepthModel.from_pretrained("tiny", registry=reg, cache=tmp_path / "cache", threads=1)
    assert hits == ["/tiny.onnx"]                                      # the cache answered
    assert again.source == m.source
    assert [p.name for p in (tmp_path / "cache").iterdir()] == [f"tiny-{reg['tiny'].sha256[:12]}.onnx"]


def test_a_corrupted_cache_file_is_fetched_again(server, tmp_path):
    www, base, hits = server
    reg = _registry(www, base)
    path = fetch("tiny", registry=reg, folder=tmp_path)
    path.write_bytes(b"tampered")
    assert fetch("tiny", registry=reg, folder=tmp_path) == path and len(hits) == 2
    assert hashlib.sha256(path.read_bytes()).hexdigest() == reg["tiny"].sha256


def test_a_wrong_checksum_is_refused_and_nothing_is_kept(server, tmp_path):
    www, base, _ = server
    reg = _registry(www, base, corrupt=True)
    with pytest.raises(ChecksumError, match="not the registry's"):
        DepthModel.from_pretrained("tiny", registry=reg, cache=tmp_path / "c")
    assert list((tmp_path / "c").iterdir()) == []


def test_missing_file_and_dead_server_fail_clearly(server, tmp_path):
    www, base, _ = server
    reg = _registry(www, base)
    gone = {"tiny": PretrainedSpec(**{**reg["tiny"].__dict__, "url": f"{base}/missing.onnx"})}
    with pytest.raises(ModelDownloadError, match="404"):
        fetch("tiny", registry=gone, folder=tmp_path / "a")
    dead = {"tiny": PretrainedSpec(**{**reg["tiny"].__dict__, "url": "http://127.0.0.1:9/tiny.onnx"})}   # discard port
    with pytest.raises(ModelDownloadError, match="could not download"):
        fetch("tiny", registry=dead, folder=tmp_path / "b", timeout_s=2)
    assert list((tmp_path / "a").iterdir()) == [] and list((tmp_path / "b").iterdir()) == []


def test_unknown_names_and_bad_entries_are_named():
    with pytest.raises(InvalidInputError, match="depth-anything-v2-small"):
        DepthModel.from_pretrained("midas-huge")
    with pytest.raises(InvalidInputError, match="sha256"):
        PretrainedSpec(url="https://x/y.onnx", sha256="abc", input_size=(1, 1), output="metric")
    with pytest.raises(InvalidInputError, match="url"):
        PretrainedSpec(url="file:///etc/passwd", sha256="0" * 64, input_size=(1, 1), output="metric")


def test_the_registry_entries_are_well_formed():
    from fastobstacle.depth.model import ENCODINGS

    for name, spec in PRETRAINED.items():
        assert spec.url.startswith("https://") and spec.output in ENCODINGS and spec.licence, name
        assert all(v % 14 == 0 for v in spec.input_size), name      # ViT patches
