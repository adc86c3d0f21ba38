/* SHA-256 (FIPS 180-4) of a byte string: the exported controller checks its resource with it, and
 * every FMU of the framework its serialized states. */
#ifndef ESN_FMU_SHA256_H
#define ESN_FMU_SHA256_H

#include <stddef.h>

/* Writes the digest of data[0 .. n-1] as 64 lowercase hex digits and a NUL into hex[65]. */
void sha256_hex(const unsigned char *data, size_t n, char hex[65]);

#endif
