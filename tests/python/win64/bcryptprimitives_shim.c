/* Test-only stand-in for Windows' bcryptprimitives.dll, which wine 8.0 (Debian 12) lacks.
 *
 * Rust's standard library for x86_64-pc-windows-gnu imports ProcessPrng from
 * bcryptprimitives.dll (present on Windows 10 and later). Under wine 8.0 a Rust
 * executable or DLL therefore fails to load (c0000135). Placed beside the test host's
 * .exe, this DLL provides ProcessPrng by forwarding to RtlGenRandom (advapi32's
 * SystemFunction036), which wine has.
 *
 * Never ship it in an FMU: real Windows has the system DLL, and an FMU must load nothing
 * of its own outside its binary. Built by tests/python/test_win64.py:
 *   x86_64-w64-mingw32-gcc -shared -O2 -o bcryptprimitives.dll bcryptprimitives_shim.c \
 *       bcryptprimitives_shim.def -ladvapi32
 */
#include <windows.h>

BOOLEAN WINAPI SystemFunction036(PVOID buffer, ULONG length);

BOOL WINAPI ProcessPrng(PBYTE data, SIZE_T length)
{
    while (length > 0) {
        ULONG chunk = length > 0x40000000 ? 0x40000000 : (ULONG)length;
        if (!SystemFunction036(data, chunk)) {
            return FALSE;
        }
        data += chunk;
        length -= chunk;
    }
    return TRUE;
}
