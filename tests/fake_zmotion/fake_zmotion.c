/*
 * fake_zmotion.c - a TEST DOUBLE of Zmotion's libzmotion.so (zmc-gait's own code).
 *
 * It exports the ZMC_* calls zmc-gait's ctypes binding (hil/zmotion/binding.py) uses, with
 * the vendor header's signatures (zmotion.h: int32 results, ZMC_HANDLE = void*, uint8/uint16/
 * uint32 arguments, caller-owned reply buffers), and hands every call that needs a controller
 * to a simulated controller over a loopback TCP socket: the "zmotion door" of zmc-gait's
 * simulator (hil/link/zmotion_door.py). The address comes from the environment variable
 * ZMOTION_FAKE_ADDR ("127.0.0.1:PORT"). The wire format is described in docs/protocol.md,
 * section "The fake libzmotion.so (test double)".
 *
 * Request : u32 body length, then body = fields, each u32 length + bytes; field 0 = call name.
 * Reply   : i32 result code, u32 payload length, payload bytes.
 * All integers big-endian.
 *
 * It follows the real library's rules as measured on the two public Linux builds: the file
 * name ZMC_MakeOneFileZpj takes is at most 25 bytes and ends .bas/.plc (20013 "File name too
 * long." / 20011 "file error." otherwise), a folder of 1000 bytes or more aborts (SIGABRT),
 * basdir comes back as the folder with a trailing '/', codes outside the library's table have
 * no description (NULL: 20003 reply timeout, 20009 invalid handle, ...), and ZMC_LinuxLibInit
 * prints a line on standard output, as the 192k build prints "DebugSwitch to 2!".
 *
 * It is NOT the vendor library and speaks none of the vendor's protocol. Built by the tests:
 *     cc -shared -fPIC -o libzmotion.so fake_zmotion.c
 */
#include <arpa/inet.h>
#include <errno.h>
#include <stdbool.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <unistd.h>

typedef unsigned char uint8;
typedef unsigned short uint16;
typedef unsigned int uint32;
typedef int int32;
typedef void *ZMC_HANDLE;

#define ERR_OK 0
/* codes of this fake (the real library's own codes are 20000+ and 30000+ too) */
#define FAKE_ERR_NOT_INIT 20001   /* ZMC_LinuxLibInit not called */
#define FAKE_ERR_CMD_TOO_LONG 20002
#define FAKE_ERR_OPEN 20010       /* what the real 192k build returns when it cannot connect (no text) */
#define FAKE_ERR_NO_FILE 20014    /* the real code: "File not exist." */
#define FAKE_ERR_REPLY_TIMEOUT 20003 /* the real code: command or reply timed out (no text) */
#define FAKE_ERR_FILE 20011       /* the real code: "file error." (cannot read, wrong ending) */
#define FAKE_ERR_NAME 20013       /* the real code: "File name too long." (over 25 bytes) */
#define FAKE_ERR_ZPJ 30002        /* zpj buffer not made by ZMC_MakeOneFileZpj: a bad parameter */
#define FAKE_ERR_HANDLE 20009     /* the real code: invalid handle (no text) */
#define FAKE_MAX_NAME 25
#define FAKE_MAX_FOLDER 1000
#define FAKE_ERR_NOACK 30000
#define FAKE_ERR_ACK 30001
#define FAKE_ERR_PARAM 30002

#define ZPJ_MAGIC "FAKEZPJ1"
#define ZPJ_BUF 4096              /* the vendor helper passes char[4096] */

struct fake_handle {
    uint32 magic;
    int fd;
    uint32 timeout_ms;
};
#define HANDLE_MAGIC 0x5a4d4331u

static int g_inited = 0;
static uint32 g_baud = 38400, g_bytesize = 8, g_parity = 0, g_stopbits = 1;

/* The texts the real library (the public 192k Linux build) has for the codes this fake returns;
 * every other code has none there (NULL), and none here: 20002, 20003, 20009, 20010, 30000-30002,
 * and the controller's own codes the simulator answers online commands with (2001, 2033, 2082). */
static const struct { int32 code; const char *text; } g_errtext[] = {
    {0, "No error"},
    {FAKE_ERR_NOT_INIT, "Unknown error."},
    {20005, "Connect too many."},
    {FAKE_ERR_FILE, "file error."},
    {FAKE_ERR_NAME, "File name too long."},
    {FAKE_ERR_NO_FILE, "File not exist."},
    {20031, "Controller is Locked."},
};

const char *ZMC_GetErrcodeDescription(int32 code)
{
    for (size_t i = 0; i < sizeof(g_errtext) / sizeof(g_errtext[0]); i++)
        if (g_errtext[i].code == code)
            return g_errtext[i].text;
    return NULL; /* as the real library: no text outside its table */
}

bool ZMC_LinuxLibInit(void) /* bool in the vendor header */
{
    g_inited = 1;
    printf("fake-zmotion: DebugSwitch to 2!\n"); /* stdout noise, as the 192k build */
    fflush(stdout);
    return true;
}

/* ------------------------------------------------------------------ wire */
static int write_all(int fd, const void *p, size_t n)
{
    const char *c = p;
    while (n) {
        ssize_t k = send(fd, c, n, MSG_NOSIGNAL);
        if (k < 0) {
            if (errno == EINTR)
                continue;
            return -1;
        }
        c += k;
        n -= (size_t)k;
    }
    return 0;
}

static int read_all(int fd, void *p, size_t n)
{
    char *c = p;
    while (n) {
        ssize_t k = recv(fd, c, n, 0);
        if (k < 0 && errno == EINTR)
            continue;
        if (k <= 0)
            return -1;
        c += k;
        n -= (size_t)k;
    }
    return 0;
}

static void put_u32(unsigned char *b, uint32 v)
{
    b[0] = v >> 24; b[1] = v >> 16; b[2] = v >> 8; b[3] = v;
}

static uint32 get_u32(const unsigned char *b)
{
    return ((uint32)b[0] << 24) | ((uint32)b[1] << 16) | ((uint32)b[2] << 8) | b[3];
}

/* Send a call with nf fields; read the reply into out (at most cap bytes kept, the rest is
 * drained). Returns the call's result code; *outlen = payload bytes kept. */
static int32 call(struct fake_handle *h, int nf, const void *const *f, const uint32 *len,
                  void *out, uint32 cap, uint32 *outlen)
{
    uint32 total = 0;
    for (int i = 0; i < nf; i++)
        total += 4 + len[i];
    unsigned char *req = malloc(4 + (size_t)total);
    if (!req)
        return FAKE_ERR_PARAM;
    put_u32(req, total);
    size_t o = 4;
    for (int i = 0; i < nf; i++) {
        put_u32(req + o, len[i]);
        o += 4;
        if (len[i])
            memcpy(req + o, f[i], len[i]);
        o += len[i];
    }
    int bad = write_all(h->fd, req, o);
    free(req);
    if (bad)
        return FAKE_ERR_NOACK;
    unsigned char hdr[8];
    if (read_all(h->fd, hdr, 8))
        return FAKE_ERR_REPLY_TIMEOUT;
    int32 code = (int32)get_u32(hdr);
    uint32 n = get_u32(hdr + 4);
    uint32 keep = n < cap ? n : cap;
    if (keep && read_all(h->fd, out, keep))
        return FAKE_ERR_ACK;
    char sink[512];
    for (uint32 rest = n - keep; rest;) {
        uint32 k = rest < sizeof sink ? rest : sizeof sink;
        if (read_all(h->fd, sink, k))
            return FAKE_ERR_ACK;
        rest -= k;
    }
    if (outlen)
        *outlen = keep;
    return code;
}

static struct fake_handle *valid(ZMC_HANDLE p)
{
    struct fake_handle *h = p;
    return (h && h->magic == HANDLE_MAGIC && h->fd >= 0) ? h : NULL;
}

static void set_timeout(struct fake_handle *h)
{
    struct timeval tv;
    tv.tv_sec = h->timeout_ms / 1000;
    tv.tv_usec = (h->timeout_ms % 1000) * 1000;
    setsockopt(h->fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
}

static int32 do_open(const char *kind, const char *where, ZMC_HANDLE *phandle)
{
    if (!phandle)
        return FAKE_ERR_PARAM;
    *phandle = NULL;
    if (!g_inited)
        return FAKE_ERR_NOT_INIT;
    const char *addr = getenv("ZMOTION_FAKE_ADDR");
    if (!addr)
        return FAKE_ERR_OPEN;
    char host[64];
    const char *colon = strrchr(addr, ':');
    if (!colon || (size_t)(colon - addr) >= sizeof host)
        return FAKE_ERR_OPEN;
    memcpy(host, addr, (size_t)(colon - addr));
    host[colon - addr] = 0;
    struct sockaddr_in sa;
    memset(&sa, 0, sizeof sa);
    sa.sin_family = AF_INET;
    sa.sin_port = htons((uint16)atoi(colon + 1));
    if (inet_pton(AF_INET, host, &sa.sin_addr) != 1)
        return FAKE_ERR_OPEN;
    int fd = socket(AF_INET, SOCK_STREAM, 0);
    if (fd < 0)
        return FAKE_ERR_OPEN;
    if (connect(fd, (struct sockaddr *)&sa, sizeof sa)) {
        close(fd);
        return FAKE_ERR_OPEN;
    }
    int one = 1;
    setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
    struct fake_handle *h = calloc(1, sizeof *h);
    if (!h) {
        close(fd);
        return FAKE_ERR_PARAM;
    }
    h->magic = HANDLE_MAGIC;
    h->fd = fd;
    h->timeout_ms = 5000; /* ZMC_DEFAULT_TIMEOUT */
    set_timeout(h);
    char settings[96];
    snprintf(settings, sizeof settings, "%u %u %u %u", g_baud, g_bytesize, g_parity, g_stopbits);
    const void *f[] = {"OPEN", kind, where, settings};
    uint32 l[] = {4, (uint32)strlen(kind), (uint32)strlen(where), (uint32)strlen(settings)};
    int32 code = call(h, 4, f, l, NULL, 0, NULL);
    if (code != ERR_OK) {
        close(fd);
        h->magic = 0;
        free(h);
        return code;
    }
    *phandle = h;
    return ERR_OK;
}

int32 ZMC_SetComDefaultBaud(uint32 baud, uint32 bytesize, uint32 parity, uint32 stopbits)
{
    if (!baud || bytesize < 5 || bytesize > 8 || parity > 2 || stopbits > 2)
        return FAKE_ERR_PARAM;
    g_baud = baud; g_bytesize = bytesize; g_parity = parity; g_stopbits = stopbits;
    return ERR_OK;
}

int32 ZMC_OpenCom(uint32 comid, ZMC_HANDLE *phandle)
{
    char dev[32];
    snprintf(dev, sizeof dev, "/dev/ttyS%u", comid); /* what the Linux library opens */
    return do_open("com", dev, phandle);
}

int32 ZMC_OpenEth(char *ipaddr, ZMC_HANDLE *phandle)
{
    if (!ipaddr)
        return FAKE_ERR_PARAM;
    return do_open("eth", ipaddr, phandle);
}

int32 ZMC_SetTimeOut(ZMC_HANDLE handle, uint32 timems)
{
    struct fake_handle *h = valid(handle);
    if (!h)
        return FAKE_ERR_HANDLE;
    h->timeout_ms = timems;
    set_timeout(h);
    return ERR_OK;
}

int32 ZMC_Close(ZMC_HANDLE handle)
{
    struct fake_handle *h = valid(handle);
    if (!h)
        return FAKE_ERR_HANDLE;
    const void *f[] = {"CLOSE"};
    uint32 l[] = {5};
    call(h, 1, f, l, NULL, 0, NULL);
    close(h->fd);
    h->fd = -1;
    h->magic = 0;
    free(h);
    return ERR_OK;
}

static int32 text_call(const char *name, ZMC_HANDLE handle, const char *cmd, char *resp, uint32 resplen)
{
    struct fake_handle *h = valid(handle);
    if (!h)
        return FAKE_ERR_HANDLE;
    if (!cmd)
        return FAKE_ERR_PARAM;
    size_t n = strlen(cmd);
    if (n > 1000)
        return FAKE_ERR_CMD_TOO_LONG;
    const void *f[] = {name, cmd};
    uint32 l[] = {(uint32)strlen(name), (uint32)n};
    uint32 got = 0;
    uint32 cap = (resp && resplen) ? resplen - 1 : 0; /* room for the NUL */
    int32 code = call(h, 2, f, l, resp, cap, &got);
    if (resp && resplen)
        resp[got] = 0;
    return code;
}

int32 ZMC_Execute(ZMC_HANDLE handle, const char *pszCommand, uint32 uimswait, char *psResponse,
                  uint32 uiResponseLength)
{
    (void)uimswait;
    return text_call("EXEC", handle, pszCommand, psResponse, uiResponseLength);
}

int32 ZMC_DirectCommand(ZMC_HANDLE handle, const char *pszCommand, char *psResponse, uint32 uiResponseLength)
{
    return text_call("DIRECT", handle, pszCommand, psResponse, uiResponseLength);
}

int32 ZMC_ReadMessage(ZMC_HANDLE handle, char *pbuff, uint32 uimax, uint32 *puiread)
{
    struct fake_handle *h = valid(handle);
    if (!h)
        return FAKE_ERR_HANDLE;
    if (!pbuff || !puiread)
        return FAKE_ERR_PARAM;
    char maxs[16];
    snprintf(maxs, sizeof maxs, "%u", uimax);
    const void *f[] = {"READMSG", maxs};
    uint32 l[] = {7, (uint32)strlen(maxs)};
    uint32 got = 0;
    int32 code = call(h, 2, f, l, pbuff, uimax, &got);
    *puiread = got;
    if (got < uimax)
        pbuff[got] = 0;
    return code;
}

int32 ZMC_GetState(ZMC_HANDLE handle, uint8 *pstate)
{
    struct fake_handle *h = valid(handle);
    if (!h)
        return FAKE_ERR_HANDLE;
    if (!pstate)
        return FAKE_ERR_PARAM;
    const void *f[] = {"STATE"};
    uint32 l[] = {5};
    unsigned char s = 0;
    uint32 got = 0;
    int32 code = call(h, 1, f, l, &s, 1, &got);
    if (code == ERR_OK && got != 1)
        return FAKE_ERR_ACK;
    *pstate = s;
    return code;
}

static int32 simple(ZMC_HANDLE handle, const char *name)
{
    struct fake_handle *h = valid(handle);
    if (!h)
        return FAKE_ERR_HANDLE;
    const void *f[] = {name};
    uint32 l[] = {(uint32)strlen(name)};
    return call(h, 1, f, l, NULL, 0, NULL);
}

int32 ZMC_Resume(ZMC_HANDLE handle) { return simple(handle, "RESUME"); }
int32 ZMC_Pause(ZMC_HANDLE handle) { return simple(handle, "PAUSE"); }
int32 ZMC_Stop(ZMC_HANDLE handle) { return simple(handle, "STOP"); }

/* ------------------------------------------------------------------ download */
int32 ZMC_MakeOneFileZpj(void *pZpjBuff, char *pBasDir, const char *pBasfilename)
{
    if (!pZpjBuff || !pBasDir || !pBasfilename)
        return FAKE_ERR_PARAM;
    const char *slash0 = strrchr(pBasfilename, '/');
    const char *fname = slash0 ? slash0 + 1 : pBasfilename;
    size_t flen = strlen(fname);
    if (slash0 && (size_t)(slash0 - pBasfilename) >= FAKE_MAX_FOLDER)
        abort(); /* the real builds overflow a buffer here */
    if (flen > FAKE_MAX_NAME)
        return FAKE_ERR_NAME;
    if (flen < 4 || (strcasecmp(fname + flen - 4, ".bas") && strcasecmp(fname + flen - 4, ".plc")))
        return FAKE_ERR_FILE;
    FILE *fp = fopen(pBasfilename, "rb");
    if (!fp)
        return FAKE_ERR_NO_FILE;
    fclose(fp);
    size_t n = strlen(pBasfilename);
    if (n + sizeof ZPJ_MAGIC + 1 > ZPJ_BUF)
        return FAKE_ERR_PARAM;
    /* the "binary zpj": magic, then the file name (a real one lists the project's files) */
    memset(pZpjBuff, 0, ZPJ_BUF);
    memcpy(pZpjBuff, ZPJ_MAGIC, sizeof ZPJ_MAGIC);
    memcpy((char *)pZpjBuff + sizeof ZPJ_MAGIC, pBasfilename, n + 1);
    const char *slash = strrchr(pBasfilename, '/');
    size_t d = slash ? (size_t)(slash - pBasfilename + 1) : 0;
    memcpy(pBasDir, pBasfilename, d);
    pBasDir[d] = 0;
    return ERR_OK;
}

static int32 download(const char *mode, ZMC_HANDLE handle, void *pzpj, const char *pBasDir,
                      const char *pPass, uint32 uid)
{
    struct fake_handle *h = valid(handle);
    if (!h)
        return FAKE_ERR_HANDLE;
    if (!pzpj || !pBasDir)
        return FAKE_ERR_PARAM;
    if (memcmp(pzpj, ZPJ_MAGIC, sizeof ZPJ_MAGIC))
        return FAKE_ERR_ZPJ;
    const char *path = (const char *)pzpj + sizeof ZPJ_MAGIC;
    FILE *fp = fopen(path, "rb");
    if (!fp)
        return FAKE_ERR_FILE;
    size_t cap = 1 << 16, n = 0;
    char *data = malloc(cap);
    for (;;) {
        if (!data) {
            fclose(fp);
            return FAKE_ERR_PARAM;
        }
        n += fread(data + n, 1, cap - n, fp);
        if (n < cap)
            break;
        cap *= 2;
        char *more = realloc(data, cap);
        if (!more)
            free(data);
        data = more;
    }
    fclose(fp);
    const char *base = strrchr(path, '/');
    base = base ? base + 1 : path;
    char uids[16];
    snprintf(uids, sizeof uids, "%u", uid);
    const char *pass = pPass ? pPass : "";
    const void *f[] = {"DOWN", mode, base, data, pass, uids};
    uint32 l[] = {4, (uint32)strlen(mode), (uint32)strlen(base), (uint32)n, (uint32)strlen(pass),
                  (uint32)strlen(uids)};
    int32 code = call(h, 6, f, l, NULL, 0, NULL);
    free(data);
    return code;
}

int32 ZMC_MakeZarAndRamRun2(ZMC_HANDLE handle, void *pzpj, const char *pBasDir, const char *pPass, uint32 uid)
{
    return download("ram", handle, pzpj, pBasDir, pPass, uid);
}

int32 ZMC_MakeZarAndDown2(ZMC_HANDLE handle, void *pzpj, const char *pBasDir, const char *pPass, uint32 uid)
{
    return download("rom", handle, pzpj, pBasDir, pPass, uid);
}

/* ------------------------------------------------------------------ Modbus registers */
uint32 ZMC_Modbus_Get4x(ZMC_HANDLE handle, uint16 start, uint16 inum, uint16 *pdata)
{
    struct fake_handle *h = valid(handle);
    if (!h)
        return FAKE_ERR_HANDLE;
    if (!pdata && inum)
        return FAKE_ERR_PARAM;
    char a[16], b[16];
    snprintf(a, sizeof a, "%u", start);
    snprintf(b, sizeof b, "%u", inum);
    const void *f[] = {"GET4X", a, b};
    uint32 l[] = {5, (uint32)strlen(a), (uint32)strlen(b)};
    unsigned char *raw = malloc(2 * (size_t)inum + 1);
    uint32 got = 0;
    int32 code = call(h, 3, f, l, raw, 2u * inum, &got);
    if (code == ERR_OK) {
        if (got != 2u * inum)
            code = FAKE_ERR_ACK;
        else
            for (uint32 i = 0; i < inum; i++)
                pdata[i] = (uint16)((raw[2 * i] << 8) | raw[2 * i + 1]);
    }
    free(raw);
    return (uint32)code;
}

uint32 ZMC_Modbus_Set4x(ZMC_HANDLE handle, uint16 start, uint16 inum, uint16 *pdata)
{
    struct fake_handle *h = valid(handle);
    if (!h)
        return FAKE_ERR_HANDLE;
    if (!pdata && inum)
        return FAKE_ERR_PARAM;
    char a[16];
    snprintf(a, sizeof a, "%u", start);
    unsigned char *raw = malloc(2 * (size_t)inum + 1);
    for (uint32 i = 0; i < inum; i++) {
        raw[2 * i] = pdata[i] >> 8;
        raw[2 * i + 1] = pdata[i] & 0xff;
    }
    const void *f[] = {"SET4X", a, raw};
    uint32 l[] = {5, (uint32)strlen(a), 2u * inum};
    int32 code = call(h, 3, f, l, NULL, 0, NULL);
    free(raw);
    return (uint32)code;
}
