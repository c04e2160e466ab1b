"""The console's web logins: scrypt-hashed passwords (hashlib) and their check.

Kept apart from the site's Zenoh identities: a web login says who clicked; the console's own
Zenoh session (the site file's ``zenoh`` section) is what the bus sees.
"""

from __future__ import annotations

import hashlib
import hmac
import secrets

from darkpath.schemas.config import ConsoleUser

SCRYPT_N = 2**14
SCRYPT_R = 8
SCRYPT_P = 1
MIN_PASSWORD = 8


class AccountError(ValueError):
    """A password or stored hash that cannot be used."""


def hash_password(password: str, *, n: int = SCRYPT_N, r: int = SCRYPT_R, p: int = SCRYPT_P) -> str:
    """``scrypt$n$r$p$salt$hash`` (hex) for the site file."""
    if len(password) < MIN_PASSWORD:
        raise AccountError(f"a console password needs at least {MIN_PASSWORD} characters")
    salt = secrets.token_bytes(16)
    digest = hashlib.scrypt(password.encode(), salt=salt, n=n, r=r, p=p, dklen=32)
    return f"scrypt${n}${r}${p}${salt.hex()}${digest.hex()}"


def verify_password(stored: str, password: str) -> bool:
    """True when ``password`` matches the ``scrypt$...`` string; a malformed one never does."""
    parts = stored.split("$")
    if len(parts) != 6 or parts[0] != "scrypt":
        return False
    try:
        n, r, p = (int(x) for x in parts[1:4])
        salt, want = bytes.fromhex(parts[4]), bytes.fromhex(parts[5])
        got = hashlib.scrypt(password.encode(), salt=salt, n=n, r=r, p=p, dklen=len(want))
    except (ValueError, MemoryError):
        return False
    return hmac.compare_digest(got, want)


def authenticate(users: dict[str, ConsoleUser], name: str, password: str) -> ConsoleUser | None:
    """The user when the name exists and the password matches, else None."""
    user = users.get(name)
    if user is None:
        verify_password(_DUMMY, password)  # same work for an unknown name as for a wrong password
        return None
    return user if verify_password(user.password_scrypt, password) else None


_DUMMY = f"scrypt${SCRYPT_N}${SCRYPT_R}${SCRYPT_P}${'00' * 16}${'00' * 32}"
