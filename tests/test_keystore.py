"""scripts/sros2_keystore.sh: an SROS2 keystore made with openssl, checked with openssl."""
from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parent.parent / "scripts" / "sros2_keystore.sh"
pytestmark = pytest.mark.skipif(shutil.which("openssl") is None, reason="openssl is not installed")


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["bash", str(SCRIPT), *args], capture_output=True, text=True, timeout=60)


def _openssl(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["openssl", *args], capture_output=True, text=True, timeout=30)


def test_keystore_has_signed_enclaves_per_robot(tmp_path: Path) -> None:
    keystore = tmp_path / "keystore"
    assert _run(str(keystore), "--robots", "2", "--domain", "7").returncode == 0
    ca = keystore / "public" / "ca.cert.pem"
    for enclave in ("workstation", "robot_0", "robot_1"):
        folder = keystore / "enclaves" / enclave
        assert _openssl("verify", "-CAfile", str(ca), str(folder / "cert.pem")).returncode == 0
        subject = _openssl("x509", "-in", str(folder / "cert.pem"), "-noout", "-subject").stdout
        assert f"/{enclave}" in subject
        for signed in ("permissions.p7s", "governance.p7s"):
            check = _openssl("smime", "-verify", "-in", str(folder / signed), "-CAfile", str(ca), "-text")
            assert check.returncode == 0, check.stderr
    permissions = (keystore / "enclaves" / "robot_1" / "permissions.xml").read_text()
    publish = permissions.split("<publish>")[1].split("</publish>")[0]
    assert "rt/robot_1/*" in publish and "rt/robot_0" not in publish and "<topic>*</topic>" not in publish
    assert "<id>7</id>" in permissions


def test_keystore_is_idempotent_and_checks_arguments(tmp_path: Path) -> None:
    keystore = tmp_path / "keystore"
    assert _run(str(keystore), "--robots", "1").returncode == 0
    key = (keystore / "enclaves" / "robot_0" / "key.pem").read_bytes()
    assert _run(str(keystore), "--robots", "1").returncode == 0
    assert (keystore / "enclaves" / "robot_0" / "key.pem").read_bytes() == key
    bad = _run(str(keystore), "--robots", "zero")
    assert bad.returncode == 2 and "--robots" in bad.stderr
