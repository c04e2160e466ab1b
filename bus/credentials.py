"""A site's credentials: a site CA, one certificate per role, and where they live.

``darkpath secure init`` writes, in the site's security folder::

    ca.pem ca-key.pem                 the site CA (keep ca-key.pem off the site's hosts)
    <identity>.pem <identity>-key.pem one per identity; the certificate's common name is the
                                      identity the router's access control knows it by

Identities: ``router``, ``core`` (fusion, scorer), ``bridge``, ``robot`` (the ROS side of the
bridge: reads goals, writes its pose), ``operator``, ``viewer`` and ``camera-<name>`` per camera.
"""

from __future__ import annotations

import datetime as dt
import ipaddress
import os
from dataclasses import dataclass
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

ROLES = ("core", "bridge", "robot", "operator", "viewer")
CA_NAME = "ca"
ROUTER = "router"
VALID_DAYS = 3650


def camera_identity(camera: str) -> str:
    return f"camera-{camera}"


@dataclass(frozen=True)
class Identity:
    """The certificate and key files of one identity in a security folder."""

    name: str
    certificate: Path
    private_key: Path


def identity(folder: Path, name: str) -> Identity:
    return Identity(name, folder / f"{name}.pem", folder / f"{name}-key.pem")


def ca_certificate(folder: Path) -> Path:
    return folder / f"{CA_NAME}.pem"


def _key() -> ec.EllipticCurvePrivateKey:
    return ec.generate_private_key(ec.SECP256R1())


def _write_key(path: Path, key: ec.EllipticCurvePrivateKey) -> None:
    data = key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                             serialization.NoEncryption())
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(data)


def _name(cn: str, site: str) -> x509.Name:
    return x509.Name([x509.NameAttribute(NameOID.ORGANIZATION_NAME, f"darkpath {site}"),
                      x509.NameAttribute(NameOID.COMMON_NAME, cn)])


def _sans(hosts: list[str]) -> list[x509.GeneralName]:
    out: list[x509.GeneralName] = []
    for h in hosts:
        try:
            out.append(x509.IPAddress(ipaddress.ip_address(h)))
        except ValueError:
            out.append(x509.DNSName(h))
    return out


def make_ca(folder: Path, site: str) -> tuple[x509.Certificate, ec.EllipticCurvePrivateKey]:
    key = _key()
    now = dt.datetime.now(dt.UTC)
    cert = (
        x509.CertificateBuilder().subject_name(_name(f"darkpath {site} CA", site))
        .issuer_name(_name(f"darkpath {site} CA", site)).public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - dt.timedelta(minutes=5)).not_valid_after(now + dt.timedelta(days=VALID_DAYS))
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(x509.KeyUsage(digital_signature=False, content_commitment=False,
                                     key_encipherment=False, data_encipherment=False,
                                     key_agreement=False, key_cert_sign=True, crl_sign=True,
                                     encipher_only=False, decipher_only=False), critical=True)
        .sign(key, hashes.SHA256())
    )
    ca_certificate(folder).write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    _write_key(folder / f"{CA_NAME}-key.pem", key)
    return cert, key


def load_ca(folder: Path) -> tuple[x509.Certificate, ec.EllipticCurvePrivateKey]:
    cert = x509.load_pem_x509_certificate(ca_certificate(folder).read_bytes())
    key = serialization.load_pem_private_key((folder / f"{CA_NAME}-key.pem").read_bytes(), None)
    assert isinstance(key, ec.EllipticCurvePrivateKey)
    return cert, key


def issue(folder: Path, site: str, name: str, ca: tuple[x509.Certificate, ec.EllipticCurvePrivateKey],
          hosts: list[str]) -> Identity:
    """A certificate with common name ``name`` for ``hosts`` (the router's names and IPs: TLS
    verifies them), signed by the site CA."""
    ca_cert, ca_key = ca
    key = _key()
    now = dt.datetime.now(dt.UTC)
    builder = (
        x509.CertificateBuilder().subject_name(_name(name, site)).issuer_name(ca_cert.subject)
        .public_key(key.public_key()).serial_number(x509.random_serial_number())
        .not_valid_before(now - dt.timedelta(minutes=5)).not_valid_after(now + dt.timedelta(days=VALID_DAYS))
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH,
                                              ExtendedKeyUsageOID.CLIENT_AUTH]), critical=False)
        .add_extension(x509.SubjectAlternativeName(_sans(hosts or [name])), critical=False)
    )
    cert = builder.sign(ca_key, hashes.SHA256())
    ident = identity(folder, name)
    ident.certificate.write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    _write_key(ident.private_key, key)
    return ident


def check_identity(folder: Path, name: str) -> list[str]:
    """Problems with one identity's files: missing, unreadable, not signed by the site CA, key
    not the certificate's, common name not ``name``, expired."""
    ident = identity(folder, name)
    ca_path = ca_certificate(folder)
    problems = [f"file {p} does not exist" for p in (ca_path, ident.certificate, ident.private_key)
                if not p.is_file()]
    if problems:
        return problems
    try:
        ca = x509.load_pem_x509_certificate(ca_path.read_bytes())
        cert = x509.load_pem_x509_certificate(ident.certificate.read_bytes())
        key = serialization.load_pem_private_key(ident.private_key.read_bytes(), None)
    except (ValueError, TypeError) as exc:
        return [f"{ident.name}: cannot read its certificate or key: {exc}"]
    try:
        cert.verify_directly_issued_by(ca)
    except (ValueError, TypeError, Exception) as exc:  # InvalidSignature has no common base
        problems.append(f"{ident.certificate}: not signed by the site CA {ca_path} ({type(exc).__name__})")
    pub = key.public_key().public_bytes(serialization.Encoding.DER,
                                        serialization.PublicFormat.SubjectPublicKeyInfo)
    if pub != cert.public_key().public_bytes(serialization.Encoding.DER,
                                             serialization.PublicFormat.SubjectPublicKeyInfo):
        problems.append(f"{ident.private_key}: is not the key of {ident.certificate}")
    cns = [a.value for a in cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)]
    if cns != [name]:
        problems.append(f"{ident.certificate}: common name {cns} is not {name!r}")
    if cert.not_valid_after_utc < dt.datetime.now(dt.UTC):
        problems.append(f"{ident.certificate}: expired on {cert.not_valid_after_utc:%Y-%m-%d}")
    return problems
