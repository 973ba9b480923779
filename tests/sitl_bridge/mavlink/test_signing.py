"""Signing key files, the keygen command, and the refusal of signing with MAVSDK."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from sitl_bridge.cli import main
from sitl_bridge.links import LinkConfigError, make_link, open_link
from sitl_bridge.mavlink.signing import (
    KEY_LEN,
    SigningKeyError,
    generate_key,
    parse_key,
    read_key_file,
    write_key_file,
)
from sitl_bridge.mavlink.urls import parse_link_url


def test_generated_keys_are_32_random_bytes() -> None:
    keys = {generate_key() for _ in range(8)}
    assert len(keys) == 8
    assert all(len(k) == KEY_LEN for k in keys)


def test_write_then_read_round_trips_with_mode_0600(tmp_path: Path) -> None:
    key = generate_key()
    path = write_key_file(tmp_path / "mavlink.key", key)
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    assert path.read_text() == key.hex() + "\n"
    assert read_key_file(path) == key
    assert list(tmp_path.iterdir()) == [path]  # no temporary file left behind


def test_existing_key_is_not_replaced_without_overwrite(tmp_path: Path) -> None:
    path = write_key_file(tmp_path / "k", generate_key())
    before = path.read_bytes()
    with pytest.raises(SigningKeyError, match="already exists"):
        write_key_file(path, generate_key())
    assert path.read_bytes() == before
    new = generate_key()
    write_key_file(path, new, overwrite=True)
    assert read_key_file(path) == new
    assert stat.S_IMODE(path.stat().st_mode) == 0o600


def test_raw_32_byte_key_file_is_accepted(tmp_path: Path) -> None:
    key = bytes(range(32))
    path = tmp_path / "raw.key"
    path.write_bytes(key)
    path.chmod(0o600)
    assert read_key_file(path) == key


@pytest.mark.parametrize("mode", [0o644, 0o640, 0o604, 0o660])
def test_key_readable_by_others_is_refused(tmp_path: Path, mode: int) -> None:
    path = write_key_file(tmp_path / "k", generate_key())
    path.chmod(mode)
    with pytest.raises(SigningKeyError, match=f"mode {mode:04o}.*chmod 600"):
        read_key_file(path)


@pytest.mark.parametrize(("content", "needle"), [
    (b"", "found 0 bytes"),
    (b"abcd\n", "64 hex characters or 32 raw bytes"),
    (b"zz" * 32, "64 hex characters"),
    (b"00" * 33, "found 66 bytes"),
])
def test_malformed_key_content_is_refused(content: bytes, needle: str) -> None:
    with pytest.raises(SigningKeyError, match=needle):
        parse_key(content, "test.key")


def test_missing_key_file_says_how_to_make_one(tmp_path: Path) -> None:
    with pytest.raises(SigningKeyError, match=r"does not exist.*swarmsearch keygen --out"):
        read_key_file(tmp_path / "nope.key")


def test_directory_is_not_a_key_file(tmp_path: Path) -> None:
    with pytest.raises(SigningKeyError, match="not a regular file"):
        read_key_file(tmp_path)


def test_keygen_command_writes_a_private_key(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "swarm.key"
    assert main(["keygen", "--out", str(out)]) == 0
    assert stat.S_IMODE(out.stat().st_mode) == 0o600
    assert len(read_key_file(out)) == KEY_LEN
    assert str(out) in capsys.readouterr().out
    first = out.read_bytes()
    assert main(["keygen", "--out", str(out)]) == 2  # refuses to replace a key
    assert "already exists" in capsys.readouterr().err
    assert out.read_bytes() == first
    assert main(["keygen", "--out", str(out), "--force"]) == 0
    assert out.read_bytes() != first


def test_keygen_into_missing_directory_is_a_clear_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["keygen", "--out", str(tmp_path / "no" / "such" / "k")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_mavsdk_backend_refuses_signing(tmp_path: Path) -> None:
    key_file = write_key_file(tmp_path / "k", generate_key())
    with pytest.raises(LinkConfigError, match=r"mavsdk backend cannot sign.*--backend pymavlink"):
        make_link("mavsdk", parse_link_url("udpin://127.0.0.1:14540"), signing_key_file=key_file)


def test_pymavlink_backend_checks_the_key_file_before_connecting(tmp_path: Path) -> None:
    key_file = write_key_file(tmp_path / "k", generate_key())
    os.chmod(key_file, 0o644)
    with pytest.raises(LinkConfigError, match="chmod 600"):
        make_link("pymavlink", parse_link_url("udpin://127.0.0.1:14540"), signing_key_file=key_file)


def test_unknown_backend_and_bad_url_are_config_errors() -> None:
    with pytest.raises(LinkConfigError, match="unknown autopilot link backend 'dronekit'"):
        make_link("dronekit", parse_link_url("udpin://0.0.0.0:14540"))
    with pytest.raises(LinkConfigError, match="unknown scheme"):
        open_link("pymavlink", "bogus://x:1")  # text URLs are parsed by the outermost entry
