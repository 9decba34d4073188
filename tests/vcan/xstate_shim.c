/*
 * LD_PRELOAD shim for Debian's user-mode-linux 6.1 (linux.uml) on hosts whose XSAVE area is
 * larger than the 832 bytes UML 6.1 reserves (any CPU with AVX-512, PKU or AMX).
 *
 * Why: UML saves a guest thread's FPU state with PTRACE_GETREGSET(NT_X86_XSTATE) into an
 * 832-byte buffer (the host kernel truncates, fine) and restores it with PTRACE_SETREGSET, which
 * the host kernel rejects with EFAULT unless the buffer is the whole XSAVE area; the guest's init
 * then dies ("userspace - ptrace set fp regs failed, errno = 14").
 * What: for NT_X86_XSTATE requests with a short buffer, keep a full-size shadow per UML buffer
 * address (one per guest thread): GET fills the shadow and copies UML's part out; SET copies
 * UML's part over the shadow (or over the host process's current state for a buffer not seen
 * yet) and writes the whole area. Every other request goes to glibc's ptrace unchanged.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <elf.h>
#include <stdarg.h>
#include <stdint.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/ptrace.h>
#include <sys/types.h>
#include <sys/uio.h>

#define SLOTS 4096
#define PROBE_LEN (64 * 1024)

typedef long (*ptrace_fn)(int, pid_t, void *, void *);

static ptrace_fn real_ptrace;
static size_t full_len;           /* host XSAVE area size for ptrace, learnt on first use */
static void *slot_key[SLOTS];
static unsigned char *slot_buf[SLOTS];
static unsigned char *scratch;

static long call_real(int req, pid_t pid, void *addr, void *data) {
    if (!real_ptrace) real_ptrace = (ptrace_fn)dlsym(RTLD_NEXT, "ptrace");
    return real_ptrace(req, pid, addr, data);
}

static unsigned char *map_bytes(size_t len) {
    void *p = mmap(NULL, len, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
    return p == MAP_FAILED ? NULL : (unsigned char *)p;
}

/* Full-size read of pid's XSAVE area into buf; -1 on error (errno from the kernel). */
static long get_full(pid_t pid, unsigned char *buf) {
    struct iovec iov = {buf, full_len};
    return call_real(PTRACE_GETREGSET, pid, (void *)(uintptr_t)NT_X86_XSTATE, &iov);
}

static int learn_size(pid_t pid) {
    if (full_len) return 0;
    unsigned char *probe = map_bytes(PROBE_LEN);
    if (!probe) return -1;
    struct iovec iov = {probe, PROBE_LEN};
    long rc = call_real(PTRACE_GETREGSET, pid, (void *)(uintptr_t)NT_X86_XSTATE, &iov);
    if (rc == 0) full_len = iov.iov_len;
    munmap(probe, PROBE_LEN);
    if (rc != 0) return -1;
    scratch = map_bytes(full_len);
    return scratch ? 0 : -1;
}

/* The shadow buffer of UML buffer `key`; created (fresh == 1) when not seen yet; NULL when full. */
static unsigned char *shadow(void *key, int *fresh) {
    size_t h = ((uintptr_t)key >> 4) % SLOTS;
    for (size_t i = 0; i < SLOTS; i++, h = (h + 1) % SLOTS) {
        if (slot_key[h] == key) { *fresh = 0; return slot_buf[h]; }
        if (slot_key[h] == NULL) {
            unsigned char *b = map_bytes(full_len);
            if (!b) return NULL;
            slot_key[h] = key;
            slot_buf[h] = b;
            *fresh = 1;
            return b;
        }
    }
    return NULL;
}

static long xstate(int req, pid_t pid, struct iovec *iov) {
    int fresh = 0;
    unsigned char *full = shadow(iov->iov_base, &fresh);
    if (!full) full = scratch, fresh = 1;
    if (req == PTRACE_GETREGSET) {
        if (get_full(pid, full) != 0) return -1;
        memcpy(iov->iov_base, full, iov->iov_len);
        return 0;
    }
    if (fresh && get_full(pid, full) != 0) return -1;
    memcpy(full, iov->iov_base, iov->iov_len);
    struct iovec whole = {full, full_len};
    return call_real(PTRACE_SETREGSET, pid, (void *)(uintptr_t)NT_X86_XSTATE, &whole);
}

long ptrace(enum __ptrace_request request, ...) {
    va_list ap;
    va_start(ap, request);
    pid_t pid = va_arg(ap, pid_t);
    void *addr = va_arg(ap, void *);
    void *data = va_arg(ap, void *);
    va_end(ap);
    int req = (int)request;
    if ((req == PTRACE_GETREGSET || req == PTRACE_SETREGSET) &&
        (uintptr_t)addr == NT_X86_XSTATE && data != NULL && learn_size(pid) == 0) {
        struct iovec *iov = (struct iovec *)data;
        if (iov->iov_len < full_len) return xstate(req, pid, iov);
    }
    return call_real(req, pid, addr, data);
}
