/*
 * alt_zmotion.c -- a SECOND, independent test double of Zmotion's libzmotion.so.
 *
 * Written from the public vendor facts alone (work/shared/spec/zmotion-pc-library.md), without
 * looking at tests/fake_zmotion/, and deliberately different from it: plain C, no Python
 * simulator behind it. It plays a controller that "runs" a downloaded .bas only as far as
 * the upload pipeline can see: it reads the .bas text, fills TABLE from its TABLE(...) lines,
 * prints the banner line (the PRINT "zmc-gait banner ..." text) through ZMC_ReadMessage, and
 * prints "zmc-gait: released" when MODBUS_REG(<start_reg>) is set to 1. Nothing ever moves.
 *
 * Exact vendor signatures (zmotion.h on Linux: __stdcall empty, ZMC_HANDLE = void*, int32
 * returns, ZMC_LinuxLibInit returns bool, ZMC_Modbus_Get4x/Set4x return uint32).
 *
 * Compile with -DALT_OMIT_OPENETH to leave ZMC_OpenEth out (a partial library).
 *
 * Behaviour variants, chosen with environment variables read at ZMC_OpenEth/ZMC_OpenCom:
 *   ALT_MAX        colon (default) | colon_nospace | equals_line | tabs | unknown | notable |
 *                  small_axes | small_table | empty
 *   ALT_TABLE_FMT  g (default, space) | dec4 ("1234.0000") | tab | crlf (trailing "\r\n") |
 *                  int | lines (one value a line) | prompt (trailing "\r\n>>")
 *   ALT_MSG_CHUNK  bytes ZMC_ReadMessage hands out per call (default: all it has)
 *   ALT_MSG_EMPTY  calls answering nread 0 before the first text (default 0)
 *   ALT_MSG_PRE    1: other lines (firmware, SERVO_PERIOD, a warning) before the banner
 *   ALT_MSG_CRLF   1: lines end "\r\n" (default "\n")
 *   ALT_MSG_NONUL  1: ZMC_ReadMessage does not NUL-terminate (fills the rest with 'X')
 *   ALT_STATE_ZERO GetState answers 0 this many times after the download before 1 (default 2)
 *   ALT_STATE      run (default) | stuck0 (never runs) | error (100 after the banner) |
 *                  flicker (every 3rd GetState answers 0 while it runs)
 *   ALT_QUERY      first: a query answers only its first item (?TABLE(i) TABLE(j) -> one value);
 *                  echo: the reply starts with the command and "\r\n"
 *   ALT_MSG_NOPROG 1: ZMC_ReadMessage answers 30002 until a program has been downloaded
 *   ALT_MSG_STALE  1: the message buffer holds an earlier program's lines (an old banner) at open
 *   ALT_RELEASED   silent: the program prints nothing when it is released
 *   ALT_RESUME     refuse_running: ZMC_Resume answers 30001 when the program already runs
 *   ALT_BASDIR     caller: ZMC_MakeOneFileZpj leaves basdir as the caller filled it
 *   ALT_SETTIMEOUT refuse: ZMC_SetTimeOut answers 30002
 *   ALT_OPEN_ERR   code ZMC_OpenEth/ZMC_OpenCom return (default 0)
 *   ALT_DOWN_ERR   code ZMC_MakeZarAndRamRun2/ZMC_MakeZarAndDown2 return
 *   ALT_EXEC_ERR   code every ZMC_Execute/ZMC_DirectCommand returns
 *   ALT_NOANSWER   execute | message | all : those calls never answer (Execute: error 30000
 *                  "no ack" after min(timeout, 50 ms); ReadMessage: always nread 0)
 *   ALT_TABLE_BAD  TABLE index whose value the controller holds off by one
 *   ALT_BANNER_BAD 1: the controller prints a banner with a different sha256
 *   ALT_REFUSE     1: the program prints "zmc-gait: refused: ..." instead of its banner and stops
 *   ALT_NODESC     1: ZMC_GetErrcodeDescription returns NULL for every code
 *   ALT_ZPJ        text (default: zpjbuf gets the .zpj text) | path (zpjbuf gets a .zpj file path)
 *   ALT_BLOCK      open | execute | message | state : that call blocks ALT_BLOCK_S seconds
 *                  (default 30) ignoring any timeout, as a library that never returns
 *   ALT_DIRECT     refuse: ZMC_DirectCommand answers 2082 (not allowed) to everything
 *   ALT_ASSIGN     refuse: an online assignment (MODBUS_REG(n)=v) answers 2082;
 *                  ignore: it answers 0 and does nothing (only ZMC_Modbus_Set4x sets a register)
 *   ALT_DPOS       star: ?*DPOS is an unknown name (2033), ?DPOS(n) works; none: both unknown
 *   ALT_LOG        file to append one line per call to (name and key arguments)
 *   ALT_STATE      ... | liar (1 whenever a program was downloaded, whatever it did)
 *   ALT_MSG_STALE  ... | after: the download leaves this program's own banner (right hash) from
 *                  an earlier run in the buffer, ahead of what the program prints now
 *
 * Hostile variants (what a broken or hostile library may do; zmc-gait must contain them):
 *   ALT_CTOR       block: the library's constructor sleeps ALT_BLOCK_S seconds (at dlopen)
 *   ALT_CRASH      execute: ZMC_Execute dies with SIGSEGV; download: the download does
 *   ALT_EXIT       download: the download call calls exit(0)
 *   ALT_NOISE      1: every call prints a line on standard output (as the 192k build does
 *                  once, "DebugSwitch to 2!", at ZMC_LinuxLibInit)
 *   ALT_ERRLINE    bytes: the description of every error is a line this long
 *
 * The real library's rules (measured on the public Linux builds; both fakes follow them):
 * ZMC_MakeOneFileZpj takes a file name of at most 25 bytes ending .bas/.plc (any case):
 * 20013 "File name too long." / 20011 "file error." otherwise; a folder of 1000 bytes or more
 * aborts (SIGABRT, a buffer overflow in the real builds); ZMC_GetErrcodeDescription returns
 * NULL for codes outside its table (20003, 20009, 20030, ...).
 */
#include <ctype.h>
#include <signal.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <time.h>
#include <unistd.h>

typedef void *ZMC_HANDLE;
typedef int32_t int32;
typedef uint32_t uint32;
typedef uint16_t uint16;
typedef uint8_t uint8;

#define ERR_OK 0
#define ERR_NOACK 30000
#define ERR_ACKERROR 30001
#define ERR_PARAM 30002
#define ERR_CMD_TOO_LONG 20002
#define ERR_UNKNOWN_NAME 2033
#define ERR_NOT_ONLINE 2082
#define ERR_NO_FILE 20014       /* the real table: "File not exist." */
#define ERR_HANDLE 20009        /* the real code: invalid handle (no text in the real table) */
#define ERR_FILE 20011          /* the real table: "file error." */
#define ERR_NAME_TOO_LONG 20013 /* the real table: "File name too long." */
#define MAX_NAME 25             /* bytes of a file name ZMC_MakeOneFileZpj takes */
#define MAX_FOLDER 1000         /* a folder this long aborts the real builds */

#define TABLE_N 320000
#define REGS_N 10000
#define MSG_N 65536
#define MAGIC 0x5a4d4341u

typedef struct {
    uint32 magic;
    int open;
    uint32 timeout_ms;
    int loaded;              /* a program was downloaded */
    int rom;                 /* downloaded with MakeZarAndDown2 (runs after ZMC_Resume) */
    int running;             /* 1 running, 0 stopped, 3 paused, 100 error */
    int state_zero_left;
    int banner_printed;
    int released;
    int start_reg;
    int empty_left;
    char banner[512];
    char msg[MSG_N];         /* PRINT output not yet read */
    size_t msg_len;
    float table[TABLE_N];
    uint16 regs[REGS_N];
} Controller;

static Controller *g_ctl; /* one controller; allocated on first open */

static const char *env(const char *name, const char *dflt) {
    const char *v = getenv(name);
    return (v && *v) ? v : dflt;
}
static long envl(const char *name, long dflt) {
    const char *v = getenv(name);
    return (v && *v) ? strtol(v, NULL, 10) : dflt;
}
static int enveq(const char *name, const char *value) { return strcmp(env(name, ""), value) == 0; }

/* one line per call: the call's name and one text argument */
static void logf_(const char *name, const char *arg) {
    if (getenv("ALT_NOISE") && *getenv("ALT_NOISE")) { printf("alt-zmotion: %s\n", name); fflush(stdout); }
    const char *path = getenv("ALT_LOG");
    if (!path || !*path) return;
    FILE *f = fopen(path, "a");
    if (!f) return;
    fprintf(f, "%s %s\n", name, arg ? arg : "");
    fclose(f);
}

static Controller *ctl(ZMC_HANDLE h) {
    Controller *c = (Controller *)h;
    if (!c || c != g_ctl || c->magic != MAGIC || !c->open) return NULL;
    return c;
}

static void msg_push(Controller *c, const char *line) {
    const char *eol = enveq("ALT_MSG_CRLF", "1") ? "\r\n" : "\n";
    size_t n = strlen(line), e = strlen(eol);
    if (c->msg_len + n + e >= MSG_N) return;
    memcpy(c->msg + c->msg_len, line, n);
    memcpy(c->msg + c->msg_len + n, eol, e);
    c->msg_len += n + e;
}

static void sleep_ms(long ms) {
    struct timespec ts = {ms / 1000, (ms % 1000) * 1000000L};
    nanosleep(&ts, NULL);
}

static void maybe_block(const char *what) {
    if (enveq("ALT_BLOCK", what)) sleep_ms(envl("ALT_BLOCK_S", 30) * 1000L);
}

/* ---------------------------------------------------------------- library */

__attribute__((constructor)) static void alt_constructor(void) {
    const char *v = getenv("ALT_CTOR");
    if (v && strcmp(v, "block") == 0) {
        const char *s = getenv("ALT_BLOCK_S");
        sleep_ms((s && *s ? strtol(s, NULL, 10) : 30) * 1000L);
    }
}

static void maybe_die(const char *what) {
    if (enveq("ALT_CRASH", what)) raise(SIGSEGV);
    if (enveq("ALT_EXIT", what)) exit(0);
}

bool ZMC_LinuxLibInit(void) {
    logf_("ZMC_LinuxLibInit", "");
    return true;
}

const char *ZMC_GetErrcodeDescription(int32 code) {
    if (enveq("ALT_NODESC", "1")) return NULL;
    long longline = envl("ALT_ERRLINE", 0);
    if (longline > 0) {
        static char *line;
        free(line);
        line = malloc((size_t)longline + 1);
        if (!line) return NULL;
        memset(line, 'E', (size_t)longline);
        line[longline] = 0;
        return line;
    }
    switch (code) {
    /* the real library's texts (the public 192k build's table); it has none for 30000-30002,
     * 20002, 20009 or the controller's codes 2033 / 2082 */
    case ERR_OK: return "No error";
    case ERR_NO_FILE: return "File not exist.";
    case ERR_FILE: return "file error.";
    case ERR_NAME_TOO_LONG: return "File name too long.";
    default: return NULL; /* as the real library: codes outside its table have no text */
    }
}

static int32 do_open(const char *what, ZMC_HANDLE *phandle) {
    logf_("open", what);
    maybe_block("open");
    if (!phandle) return ERR_PARAM;
    *phandle = NULL;
    long err = envl("ALT_OPEN_ERR", 0);
    if (err) return (int32)err;
    if (!g_ctl) {
        g_ctl = (Controller *)calloc(1, sizeof(Controller));
        if (!g_ctl) return ERR_PARAM;
    }
    memset(g_ctl, 0, sizeof(Controller));
    g_ctl->magic = MAGIC;
    g_ctl->open = 1;
    g_ctl->timeout_ms = 5000;
    g_ctl->start_reg = -1;
    if (enveq("ALT_MSG_STALE", "1")) {
        msg_push(g_ctl, "zmc-gait banner v1 sha256=0000000000000000000000000000000000000000000000000000000000000000"
                        " rows=101 axes=8 table_start=0 start_reg=9000");
        msg_push(g_ctl, "zmc-gait: released");
    }
    *phandle = (ZMC_HANDLE)g_ctl;
    return ERR_OK;
}

int32 ZMC_SetComDefaultBaud(uint32 baud, uint32 bytesize, uint32 parity, uint32 stopbits) {
    logf_("ZMC_SetComDefaultBaud", "");
    if (baud == 0 || bytesize < 5 || bytesize > 8 || parity > 2 || stopbits < 1 || stopbits > 2)
        return ERR_PARAM;
    return ERR_OK;
}

int32 ZMC_OpenCom(uint32 comid, ZMC_HANDLE *phandle) {
    char what[64];
    snprintf(what, sizeof what, "/dev/ttyS%u", comid);
    return do_open(what, phandle);
}

#ifndef ALT_OMIT_OPENETH
int32 ZMC_OpenEth(char *ipaddr, ZMC_HANDLE *phandle) {
    if (!ipaddr) return ERR_PARAM;
    /* a dotted IPv4 address, nothing else */
    int dots = 0;
    for (const char *p = ipaddr; *p; p++) {
        if (*p == '.') dots++;
        else if (!isdigit((unsigned char)*p)) return ERR_PARAM;
    }
    if (dots != 3) return ERR_PARAM;
    return do_open(ipaddr, phandle);
}
#endif

int32 ZMC_SearchEth(char *ipaddrlist, uint32 buflen, uint32 ms) {
    (void)ms;
    if (!ipaddrlist || buflen < 1) return ERR_PARAM;
    snprintf(ipaddrlist, buflen, "127.0.0.1 ");
    return ERR_OK;
}

int32 ZMC_SetTimeOut(ZMC_HANDLE h, uint32 ms) {
    Controller *c = ctl(h);
    logf_("ZMC_SetTimeOut", "");
    if (!c) return ERR_HANDLE;
    if (enveq("ALT_SETTIMEOUT", "refuse")) return ERR_PARAM;
    c->timeout_ms = ms;
    return ERR_OK;
}

int32 ZMC_Close(ZMC_HANDLE h) {
    Controller *c = ctl(h);
    logf_("ZMC_Close", "");
    if (!c) return ERR_HANDLE;
    c->open = 0;
    return ERR_OK;
}

/* ---------------------------------------------------------------- program */

/* the .zpj text ZDevelop would write for a one-file project */
int32 ZMC_MakeOneFileZpj(void *zpjbuf, char *basdir, const char *basfile) {
    logf_("ZMC_MakeOneFileZpj", basfile);
    if (!zpjbuf || !basdir || !basfile) return ERR_PARAM;
    FILE *f = fopen(basfile, "rb");
    if (!f) return ERR_NO_FILE;
    fclose(f);
    const char *slash = strrchr(basfile, '/');
    const char *name = slash ? slash + 1 : basfile;
    size_t dirlen = slash ? (size_t)(slash - basfile) : 0;
    if (dirlen >= MAX_FOLDER) abort();
    size_t nlen = strlen(name);
    if (nlen > MAX_NAME) return ERR_NAME_TOO_LONG;
    if (nlen < 4 || (strcasecmp(name + nlen - 4, ".bas") != 0 && strcasecmp(name + nlen - 4, ".plc") != 0))
        return ERR_FILE;
    if (enveq("ALT_BASDIR", "caller")) {
        if (!basdir[0]) return ERR_PARAM; /* this library expects the caller to fill it */
    } else if (dirlen) { memcpy(basdir, basfile, dirlen); basdir[dirlen] = 0; }
    else strcpy(basdir, ".");
    char text[1024];
    int n = snprintf(text, sizeof text,
                     "[ZPJ]\r\nVersion=2\r\n[Files]\r\nFileCount=1\r\nFile0=%s\r\nAutoRun0=0\r\n",
                     name);
    if (n < 0 || n >= 4096) return ERR_PARAM;
    if (enveq("ALT_ZPJ", "path")) {
        char path[4096];
        snprintf(path, sizeof path, "%s/.alt_onefile.zpj", basdir);
        FILE *z = fopen(path, "wb");
        if (!z) return ERR_NO_FILE;
        fputs(text, z);
        fclose(z);
        strcpy((char *)zpjbuf, path);
    } else {
        memcpy(zpjbuf, text, (size_t)n + 1);
    }
    return ERR_OK;
}

/* the .bas file named by a .zpj (text or path) under basdir */
static int zpj_basfile(const char *zpj, const char *basdir, char *out, size_t outlen) {
    char text[4096];
    if (strncmp(zpj, "[ZPJ]", 5) == 0) {
        snprintf(text, sizeof text, "%s", zpj);
    } else {
        FILE *z = fopen(zpj, "rb");
        if (!z) return 0;
        size_t n = fread(text, 1, sizeof text - 1, z);
        text[n] = 0;
        fclose(z);
    }
    char *p = strstr(text, "File0=");
    if (!p) return 0;
    p += 6;
    size_t k = strcspn(p, "\r\n");
    snprintf(out, outlen, "%s/%.*s", basdir, (int)k, p);
    return 1;
}

/* TABLE(start, v1, v2, ...) and TABLE(i) = v lines at the start of a line */
static void fill_table_line(Controller *c, const char *line) {
    while (*line == ' ' || *line == '\t') line++;
    if (strncasecmp(line, "TABLE(", 6) != 0) return;
    const char *p = line + 6;
    char *end;
    long idx = strtol(p, &end, 10);
    if (end == p) return;
    p = end;
    while (*p == ' ') p++;
    if (*p == ',') {
        p++;
        while (*p && *p != ')') {
            double v = strtod(p, &end);
            if (end == p) return;
            if (idx >= 0 && idx < TABLE_N) c->table[idx] = (float)v;
            idx++;
            p = end;
            while (*p == ' ') p++;
            if (*p == ',') p++;
        }
    } else if (*p == ')') {
        p++;
        while (*p == ' ') p++;
        if (*p != '=') return;
        double v = strtod(p + 1, &end);
        if (end != p + 1 && idx >= 0 && idx < TABLE_N) c->table[idx] = (float)v;
    }
}

static int32 load_program(ZMC_HANDLE h, void *zpj, const char *basdir, int rom) {
    Controller *c = ctl(h);
    if (!c) return ERR_HANDLE;
    if (!zpj || !basdir) return ERR_PARAM;
    long err = envl("ALT_DOWN_ERR", 0);
    if (err) return (int32)err;
    maybe_die("download");
    char path[4096];
    if (!zpj_basfile((const char *)zpj, basdir, path, sizeof path)) return ERR_NO_FILE;
    FILE *f = fopen(path, "rb");
    if (!f) return ERR_NO_FILE;
    memset(c->table, 0, sizeof c->table);
    memset(c->regs, 0, sizeof c->regs);
    c->banner[0] = 0;
    if (!enveq("ALT_MSG_STALE", "1")) c->msg_len = 0; /* else the old lines stay, as a buffer would */
    c->banner_printed = c->released = 0;
    c->start_reg = -1;
    char line[8192];
    while (fgets(line, sizeof line, f)) {
        fill_table_line(c, line);
        char *b = strstr(line, "PRINT \"zmc-gait banner");
        if (b && !c->banner[0]) {
            b += 7;
            size_t k = strcspn(b, "\"");
            snprintf(c->banner, sizeof c->banner, "%.*s", (int)k, b);
            char *s = strstr(c->banner, "start_reg=");
            if (s) c->start_reg = atoi(s + 10);
        }
    }
    fclose(f);
    long bad = envl("ALT_TABLE_BAD", -1);
    if (bad >= 0 && bad < TABLE_N) c->table[bad] += 1.0f;
    if (enveq("ALT_BANNER_BAD", "1")) {
        char *s = strstr(c->banner, "sha256=");
        if (s) s[7] = (s[7] == '0') ? '1' : '0';
    }
    c->loaded = 1;
    c->rom = rom;
    c->state_zero_left = (int)envl("ALT_STATE_ZERO", 2);
    c->empty_left = (int)envl("ALT_MSG_EMPTY", 0);
    c->running = rom ? 0 : 1;
    if (enveq("ALT_MSG_STALE", "after") && c->banner[0]) { /* an earlier run's lines, left behind */
        msg_push(c, c->banner);
        msg_push(c, "zmc-gait: released");
    }
    if (!rom) {
        /* what the program prints at start-up */
        if (enveq("ALT_MSG_PRE", "1")) {
            msg_push(c, "ZMC432-V2 firmware 4.93-20240101");
            msg_push(c, "SERVO_PERIOD=1000");
            msg_push(c, "WARN: file \"trot.bas\" line 3: zmc-gait banner is printed later");
        }
        if (enveq("ALT_REFUSE", "1")) {
            msg_push(c, "zmc-gait: refused: EtherCAT found 1 nodes, robot file needs 2");
            c->running = 0;
        } else if (c->banner[0]) {
            msg_push(c, c->banner);
            c->banner_printed = 1;
        }
    }
    return ERR_OK;
}

int32 ZMC_MakeZarAndRamRun2(ZMC_HANDLE h, void *zpj, const char *basdir, const char *pass, uint32 uid) {
    (void)uid;
    logf_("ZMC_MakeZarAndRamRun2", basdir);
    if (strlen(pass) > 64) return ERR_PARAM; /* a C caller passes "" (the vendor helper does) */
    return load_program(h, zpj, basdir, 0);
}

int32 ZMC_MakeZarAndDown2(ZMC_HANDLE h, void *zpj, const char *basdir, const char *pass, uint32 uid) {
    (void)uid;
    logf_("ZMC_MakeZarAndDown2", basdir);
    if (strlen(pass) > 64) return ERR_PARAM;
    return load_program(h, zpj, basdir, 1);
}

int32 ZMC_GetState(ZMC_HANDLE h, uint8 *state) {
    Controller *c = ctl(h);
    if (!c) return ERR_HANDLE;
    if (!state) return ERR_PARAM;
    maybe_block("state");
    if (!c->loaded || enveq("ALT_STATE", "stuck0")) { *state = 0; return ERR_OK; }
    if (enveq("ALT_STATE", "liar")) { *state = 1; return ERR_OK; }
    if (c->state_zero_left > 0 && c->running == 1) { c->state_zero_left--; *state = 0; return ERR_OK; }
    if (enveq("ALT_STATE", "error") && c->banner_printed) { *state = 100; return ERR_OK; }
    static unsigned flick;
    if (enveq("ALT_STATE", "flicker") && c->running == 1 && (++flick % 3) == 0) { *state = 0; return ERR_OK; }
    *state = (uint8)c->running;
    return ERR_OK;
}

int32 ZMC_Resume(ZMC_HANDLE h) {
    Controller *c = ctl(h);
    logf_("ZMC_Resume", "");
    if (!c) return ERR_HANDLE;
    if (c->loaded && c->running == 1 && enveq("ALT_RESUME", "refuse_running")) return ERR_ACKERROR;
    if (c->loaded && c->running != 1 && !enveq("ALT_REFUSE", "1")) {
        c->running = 1;
        if (c->banner[0] && !c->banner_printed) { msg_push(c, c->banner); c->banner_printed = 1; }
    }
    return ERR_OK;
}
int32 ZMC_Pause(ZMC_HANDLE h) {
    Controller *c = ctl(h);
    if (!c) return ERR_HANDLE;
    if (c->running == 1) c->running = 3;
    return ERR_OK;
}
int32 ZMC_Stop(ZMC_HANDLE h) {
    Controller *c = ctl(h);
    logf_("ZMC_Stop", "");
    if (!c) return ERR_HANDLE;
    c->running = 0;
    return ERR_OK;
}

int32 ZMC_ReadMessage(ZMC_HANDLE h, char *buf, uint32 max, uint32 *nread) {
    Controller *c = ctl(h);
    if (!c) return ERR_HANDLE;
    if (!buf || !nread || max < 1) return ERR_PARAM;
    maybe_block("message");
    if (!c->loaded && enveq("ALT_MSG_NOPROG", "1")) return ERR_PARAM;
    *nread = 0;
    int nonul = enveq("ALT_MSG_NONUL", "1");
    if (nonul) memset(buf, 'X', max);
    else buf[0] = 0;
    if (enveq("ALT_NOANSWER", "message") || enveq("ALT_NOANSWER", "all")) return ERR_OK;
    if (c->msg_len == 0) return ERR_OK;
    if (c->empty_left > 0) { c->empty_left--; return ERR_OK; }
    size_t n = c->msg_len;
    long chunk = envl("ALT_MSG_CHUNK", 0);
    if (chunk > 0 && (size_t)chunk < n) n = (size_t)chunk;
    size_t room = nonul ? max : max - 1;
    if (n > room) n = room;
    memcpy(buf, c->msg, n);
    if (!nonul) buf[n] = 0;
    memmove(c->msg, c->msg + n, c->msg_len - n);
    c->msg_len -= n;
    *nread = (uint32)n;
    return ERR_OK;
}

/* ---------------------------------------------------------------- online commands */

static void out_append(char *resp, uint32 len, size_t *used, const char *s) {
    size_t n = strlen(s);
    if (*used + n + 1 > len) n = len > *used + 1 ? len - *used - 1 : 0;
    memcpy(resp + *used, s, n);
    *used += n;
    resp[*used] = 0;
}

static void answer_max(char *resp, uint32 len, size_t *used) {
    const char *v = env("ALT_MAX", "colon");
    const char *t;
    if (!strcmp(v, "colon_nospace"))
        t = "max_axis:32\r\nmax_motor:32\r\nmax_movebuff:128\r\nmax_table:320000\r\nmax_vr:1024\r\n"
            "max_modbusreg:10000\r\nmax_task:22\r\n";
    else if (!strcmp(v, "equals_line"))
        t = "max_axis=32 max_motor=32 max_movebuff=128 max_table=320000 max_vr=1024 max_task=22";
    else if (!strcmp(v, "tabs"))
        t = "max_axis\t32\nmax_motor\t32\nmax_movebuff\t128\nmax_table\t320000\nmax_vr\t1024\n";
    else if (!strcmp(v, "unknown"))
        t = "ZMC432-V2 limits\r\nmax_axis: 32\r\nmax_frobnicate: 7\r\nmax_movebuff: 128\r\n"
            "max_table: 320000\r\nmax_file: 64 files\r\nsome line without a value\r\nmax_in: 24\r\n";
    else if (!strcmp(v, "notable"))
        t = "max_axis: 32\r\nmax_motor: 32\r\nmax_movebuff: 128\r\nmax_in: 24\r\nmax_out: 12\r\n";
    else if (!strcmp(v, "small_axes"))
        t = "max_axis: 4\r\nmax_motor: 4\r\nmax_movebuff: 128\r\nmax_table: 320000\r\n";
    else if (!strcmp(v, "small_table"))
        t = "max_axis: 32\r\nmax_movebuff: 128\r\nmax_table: 100\r\n";
    else if (!strcmp(v, "empty"))
        t = "";
    else
        t = "max_axis: 32\r\nmax_motor: 32\r\nmax_movebuff: 128\r\nmax_table: 320000\r\n"
            "max_vr: 1024\r\nmax_modbusreg: 10000\r\nmax_task: 22\r\nmax_in: 24\r\nmax_out: 12\r\n";
    out_append(resp, len, used, t);
}

static void fmt_value(char *s, size_t n, float v) {
    const char *f = env("ALT_TABLE_FMT", "g");
    if (!strcmp(f, "dec4")) snprintf(s, n, "%.4f", (double)v);
    else if (!strcmp(f, "int")) snprintf(s, n, "%ld", (long)v);
    else snprintf(s, n, "%g", (double)v);
}

static const char *value_sep(void) {
    const char *f = env("ALT_TABLE_FMT", "g");
    if (!strcmp(f, "tab")) return "\t";
    if (!strcmp(f, "lines")) return "\r\n";
    return " ";
}

/* "?TABLE(i) TABLE(j) ..." / "?TABLE(i)" / "?MODBUS_REG(n)" / "?DPOS(n)" / "?*DPOS" */
static int32 answer_query(Controller *c, const char *q, char *resp, uint32 len, size_t *used) {
    int first = 1;
    const char *p = q;
    char val[64];
    while (*p) {
        while (*p == ' ' || *p == '\t' || *p == ',') p++;
        if (!*p) break;
        char *end;
        if (!strncasecmp(p, "TABLE(", 6)) {
            long i = strtol(p + 6, &end, 10);
            if (end == p + 6 || *end != ')') return ERR_PARAM;
            if (i < 0 || i >= TABLE_N) return ERR_PARAM;
            fmt_value(val, sizeof val, c->table[i]);
            p = end + 1;
        } else if (!strncasecmp(p, "MODBUS_REG(", 11)) {
            long i = strtol(p + 11, &end, 10);
            if (end == p + 11 || *end != ')' || i < 0 || i >= REGS_N) return ERR_PARAM;
            snprintf(val, sizeof val, "%d", (int)(int16_t)c->regs[i]);
            p = end + 1;
        } else if ((!strncasecmp(p, "DPOS(", 5) || !strncasecmp(p, "MPOS(", 5)) && !enveq("ALT_DPOS", "none")) {
            long i = strtol(p + 5, &end, 10);
            if (end == p + 5 || *end != ')' || i < 0 || i >= 32) return ERR_PARAM;
            snprintf(val, sizeof val, "0");
            p = end + 1;
        } else if ((!strncasecmp(p, "*DPOS", 5) || !strncasecmp(p, "*MPOS", 5)) && !*env("ALT_DPOS", "")) {
            snprintf(val, sizeof val, "0 0 0 0 0 0 0 0");
            p += 5;
        } else {
            return ERR_UNKNOWN_NAME;
        }
        if (!first) out_append(resp, len, used, value_sep());
        out_append(resp, len, used, val);
        first = 0;
        if (enveq("ALT_QUERY", "first")) break;
    }
    const char *f = env("ALT_TABLE_FMT", "g");
    if (!strcmp(f, "crlf") || !strcmp(f, "lines")) out_append(resp, len, used, "\r\n");
    else if (!strcmp(f, "prompt")) out_append(resp, len, used, "\r\n>>");
    return ERR_OK;
}

static void maybe_release(Controller *c) {
    if (c->start_reg >= 0 && c->start_reg < REGS_N && c->regs[c->start_reg] == 1 &&
        c->running == 1 && c->banner_printed && !c->released) {
        c->released = 1;
        if (!enveq("ALT_RELEASED", "silent")) msg_push(c, "zmc-gait: released");
    }
}

static int32 one_statement(Controller *c, const char *s, char *resp, uint32 len, size_t *used) {
    while (*s == ' ' || *s == '\t') s++;
    if (!*s) return ERR_OK;
    if (*s == '?') {
        if (enveq("ALT_QUERY", "echo")) { out_append(resp, len, used, s); out_append(resp, len, used, "\r\n"); }
        if (!strncasecmp(s + 1, "*max", 4)) { answer_max(resp, len, used); return ERR_OK; }
        return answer_query(c, s + 1, resp, len, used);
    }
    if (!strncasecmp(s, "MODBUS_REG(", 11)) {
        if (enveq("ALT_ASSIGN", "refuse")) return ERR_NOT_ONLINE;
        if (enveq("ALT_ASSIGN", "ignore")) return ERR_OK;
        char *end;
        long i = strtol(s + 11, &end, 10);
        if (end == s + 11 || *end != ')' || i < 0 || i >= REGS_N) return ERR_PARAM;
        const char *p = end + 1;
        while (*p == ' ') p++;
        if (*p != '=') return ERR_PARAM;
        long v = strtol(p + 1, &end, 10);
        if (end == p + 1) return ERR_PARAM;
        c->regs[i] = (uint16)(int16_t)v;
        maybe_release(c);
        return ERR_OK;
    }
    if (!strncasecmp(s, "TABLE(", 6)) { fill_table_line(c, s); return ERR_OK; }
    if (!strncasecmp(s, "RAPIDSTOP", 9) || !strncasecmp(s, "STOPTASK", 8) ||
        !strncasecmp(s, "CANCEL", 6)) {
        return ERR_OK;
    }
    return ERR_UNKNOWN_NAME;
}

static int32 command(ZMC_HANDLE h, const char *cmd, char *resp, uint32 resplen, const char *name) {
    Controller *c = ctl(h);
    logf_(name, cmd);
    if (!c) return ERR_HANDLE;
    if (!cmd || !resp || resplen < 1) return ERR_PARAM;
    maybe_block("execute");
    resp[0] = 0;
    if (strlen(cmd) > 1000) return ERR_CMD_TOO_LONG;
    if (enveq("ALT_NOANSWER", "execute") || enveq("ALT_NOANSWER", "all")) {
        long ms = c->timeout_ms < 50 ? (long)c->timeout_ms : 50;
        sleep_ms(ms);
        return ERR_NOACK;
    }
    long err = envl("ALT_EXEC_ERR", 0);
    if (err) return (int32)err;
    size_t used = 0;
    char line[1024];
    const char *p = cmd;
    while (*p) {
        size_t k = strcspn(p, "\n");
        snprintf(line, sizeof line, "%.*s", (int)k, p);
        if (k && line[k - 1] == '\r') line[k - 1] = 0;
        int32 r = one_statement(c, line, resp, resplen, &used);
        if (r) return r;
        p += k;
        if (*p == '\n') p++;
    }
    return ERR_OK;
}

int32 ZMC_Execute(ZMC_HANDLE h, const char *cmd, uint32 ms_wait, char *resp, uint32 resplen) {
    (void)ms_wait;
    maybe_die("execute");
    return command(h, cmd, resp, resplen, "ZMC_Execute");
}

int32 ZMC_DirectCommand(ZMC_HANDLE h, const char *cmd, char *resp, uint32 resplen) {
    if (enveq("ALT_DIRECT", "refuse")) {
        if (resp && resplen) resp[0] = 0;
        return ERR_NOT_ONLINE;
    }
    return command(h, cmd, resp, resplen, "ZMC_DirectCommand");
}

/* ---------------------------------------------------------------- Modbus */

uint32 ZMC_Modbus_Get4x(ZMC_HANDLE h, uint16 start, uint16 n, uint16 *regs) {
    Controller *c = ctl(h);
    if (!c) return ERR_HANDLE;
    if (!regs) return ERR_PARAM;
    for (uint32 k = 0; k < n; k++) {
        uint32 a = (uint32)start + k;
        regs[k] = a < REGS_N ? c->regs[a] : 0; /* DPOS/MPOS floats at 10000+: all zero */
    }
    return ERR_OK;
}

uint32 ZMC_Modbus_Set4x(ZMC_HANDLE h, uint16 start, uint16 n, uint16 *regs) {
    Controller *c = ctl(h);
    if (!c) return ERR_HANDLE;
    if (!regs || (uint32)start + n > REGS_N) return ERR_PARAM;
    for (uint32 k = 0; k < n; k++) c->regs[start + k] = regs[k];
    maybe_release(c);
    return ERR_OK;
}

int32 ZMC_GetSysSpecification(ZMC_HANDLE h, void *spec) {
    Controller *c = ctl(h);
    if (!c) return ERR_HANDLE;
    if (!spec) return ERR_PARAM;
    return ERR_OK;
}
