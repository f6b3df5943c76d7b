"""``--sign-key FILE``, shared by ``quadlift sitl``, ``gcs`` and ``fly``: MAVLink 2 signing."""

from quadlift.mavlink_bridge.signing import KEY_ENV, SigningError, load_passphrase

HELP = (f"sign every MAVLink frame and accept only frames signed with the same key: FILE's "
        f"first line is the passphrase (MAVProxy's `signing key PASSPHRASE` takes the same); "
        f"without the flag, from the environment variable {KEY_ENV} if set; never on the "
        f"command line (docs/SITL.md, Signing)")


def add_sign_key(p) -> None:
    p.add_argument("--sign-key", metavar="FILE", default=None, help=HELP)


def sign_passphrase(args, error) -> str | None:
    """The passphrase the flags (or the environment) give, or None; ``error`` is the CLI's."""
    try:
        return load_passphrase(args.sign_key)
    except SigningError as e:
        raise error(str(e)) from None
