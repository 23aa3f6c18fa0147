"""MAVLink 2 signing keys and signature checks (pure: hashlib, no pymavlink)."""
