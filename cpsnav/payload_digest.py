"""The digest of a message's encoded bytes, as the content hash takes it (ours).

XXH3-128 (xxhash): the content hash needs a fingerprint that tells runs apart, not one that
withstands a forger, and a depth frame (424 KiB) digests in ~10 us with it against ~270 us
with sha256 on this kind of machine (issue 15: a frame's digest was the biggest cost of a
run after its render). The run's hash over the digests stays sha256 (cpsnav.record.hashing).
"""

import xxhash

DIGEST_BYTES = 16  # an XXH3-128 digest


def payload_digest(parts: tuple) -> bytes:
    """The digest of the concatenation of the buffers `parts` (bytes or C-contiguous arrays),
    DIGEST_BYTES long."""
    if len(parts) == 1:
        return xxhash.xxh3_128_digest(parts[0])
    h = xxhash.xxh3_128()
    for part in parts:
        h.update(part)
    return h.digest()
