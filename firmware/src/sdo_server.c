/* sdo_server.c - CiA 301 SDO server: expedited, segmented and block download,
 * expedited and segmented upload (gard_sdo_server.h). */
#include "gard_sdo_server.h"

#include <string.h>

#include "gard_canopen.h"

gard_status_t gard_sdo_server_init(gard_sdo_server_t *s, uint8_t node, uint32_t timeout_us,
                                      const gard_sdo_od_t *od)
{
    if (s == NULL || od == NULL || !gard_co_node_valid(node) || timeout_us == 0u ||
        od->info == NULL || od->read == NULL || od->write == NULL) {
        return GARD_EINVAL;
    }
    memset(s, 0, sizeof(*s));
    s->node = node;
    s->timeout_us = timeout_us;
    s->od = *od;
    s->state = GARD_SDO_SERVER_IDLE;
    return GARD_OK;
}

static void frame_start(const gard_sdo_server_t *s, gard_hal_can_frame_t *f, uint8_t cmd,
                        uint16_t index, uint8_t sub)
{
    memset(f, 0, sizeof(*f));
    f->id = GARD_CO_COB_SDO_TX + s->node;
    f->dlc = 8u;
    f->data[0] = cmd;
    gard_co_put_u16(&f->data[1], index);
    f->data[3] = sub;
}

gard_status_t gard_sdo_server_abort_frame(const gard_sdo_server_t *s, uint16_t index,
                                             uint8_t sub, uint32_t code,
                                             gard_hal_can_frame_t *resp)
{
    if (s == NULL || resp == NULL) {
        return GARD_EINVAL;
    }
    frame_start(s, resp, 0x80u, index, sub);
    gard_co_put_u32(&resp->data[4], code);
    return GARD_OK;
}

static int32_t abort_to(gard_sdo_server_t *s, uint16_t index, uint8_t sub, uint32_t code,
                        gard_hal_can_frame_t *resp)
{
    (void)gard_sdo_server_abort_frame(s, index, sub, code, resp); /* fails only on NULL resp */
    if ((s->state == GARD_SDO_SERVER_DOWNLOAD || s->state == GARD_SDO_SERVER_BLOCK_DOWNLOAD ||
         s->state == GARD_SDO_SERVER_BLOCK_END) && s->domain) {
        /* tell a streamed object its transfer died (it discards the data);
         * nothing is left to answer, so its result has no one to go to */
        (void)s->od.write(s->od.ctx, s->index, s->sub, s->offset, NULL, 0u, 0u, true);
    }
    s->state = GARD_SDO_SERVER_IDLE;
    s->aborts++;
    s->last_abort = code;
    return 1;
}

/* Start a download of `total` bytes to index:sub (segmented or block):
 * the size must match a fixed-size object, a streamed object is opened.
 * 0 or the abort code. */
static uint32_t begin_download(gard_sdo_server_t *s, uint16_t index, uint8_t sub,
                               const gard_sdo_info_t *info, uint32_t total)
{
    if (info->size != 0u && total != info->size) {
        return GARD_SDO_ABORT_LENGTH;
    }
    s->total = total;
    s->domain = info->size == 0u;
    if (s->domain) {
        const uint32_t code = s->od.write(s->od.ctx, index, sub, 0u, NULL, 0u, total, false);
        if (code != 0u) {
            return code;
        }
    }
    s->index = index;
    s->sub = sub;
    s->offset = 0u;
    return 0u;
}

/* Bytes an expedited download request {cmd} carries (s = 0: 4). */
static uint32_t expedited_len(uint8_t cmd)
{
    return ((cmd & 0x01u) != 0u) ? 4u - ((uint32_t)(cmd >> 2) & 3u) : 4u;
}

/* An expedited download (e = 1) in one frame: 0 with the 0x60 answer in
 * resp, or the abort code. Touches no transfer state, so an urgent request
 * can be served while a transfer is open. */
static uint32_t write_expedited(const gard_sdo_server_t *s, const gard_hal_can_frame_t *req,
                                const gard_sdo_info_t *info, gard_hal_can_frame_t *resp)
{
    const uint16_t index = gard_co_get_u16(&req->data[1]);
    const uint8_t sub = req->data[3];
    const uint32_t n = expedited_len(req->data[0]);
    uint32_t code;
    if (info->writable == 0u) {
        return GARD_SDO_ABORT_READ_ONLY;
    }
    if (info->size != 0u && n != info->size) {
        return GARD_SDO_ABORT_LENGTH;
    }
    if (info->size == 0u) { /* a DOMAIN written in one frame */
        code = s->od.write(s->od.ctx, index, sub, 0u, NULL, 0u, n, false);
        if (code == 0u) {
            code = s->od.write(s->od.ctx, index, sub, 0u, &req->data[4], n, n, true);
        }
    } else {
        code = s->od.write(s->od.ctx, index, sub, 0u, &req->data[4], n, n, true);
    }
    if (code == 0u) {
        frame_start(s, resp, 0x60u, index, sub);
    }
    return code;
}

/* An upload whose value fits one frame: 0 with the expedited answer in resp
 * (*whole = 1), 0 with *whole = 0 and *total set when it needs a segmented
 * upload, or the abort code. Touches no transfer state. */
static uint32_t read_expedited(const gard_sdo_server_t *s, uint16_t index, uint8_t sub,
                               const gard_sdo_info_t *info, gard_hal_can_frame_t *resp,
                               uint32_t *total, int *whole)
{
    uint8_t buf[4];
    uint32_t len = 0u;
    uint32_t code;
    *whole = 0;
    *total = 0u;
    if (info->readable == 0u) {
        return GARD_SDO_ABORT_WRITE_ONLY;
    }
    code = s->od.read(s->od.ctx, index, sub, 0u, buf, 4u, &len, total);
    if (code != 0u) {
        return code;
    }
    if (*total <= 4u && *total > 0u && len == *total) {
        frame_start(s, resp, (uint8_t)(0x43u | ((4u - *total) << 2)), index, sub);
        memcpy(&resp->data[4], buf, *total);
        *whole = 1;
    }
    return 0u;
}

static int32_t initiate_download(gard_sdo_server_t *s, const gard_hal_can_frame_t *req,
                                 gard_hal_can_frame_t *resp)
{
    uint8_t cmd = req->data[0];
    uint16_t index = gard_co_get_u16(&req->data[1]);
    uint8_t sub = req->data[3];
    gard_sdo_info_t info;
    uint32_t code;
    memset(&info, 0, sizeof(info));
    s->state = GARD_SDO_SERVER_IDLE;
    code = s->od.info(s->od.ctx, index, sub, &info);
    if (code != 0u) {
        return abort_to(s, index, sub, code, resp);
    }
    if (info.writable == 0u) {
        return abort_to(s, index, sub, GARD_SDO_ABORT_READ_ONLY, resp);
    }
    if ((cmd & 0x02u) != 0u) { /* expedited */
        code = write_expedited(s, req, &info, resp);
        return code != 0u ? abort_to(s, index, sub, code, resp) : 1;
    }
    /* segmented: the size must be indicated (we check lengths) */
    if ((cmd & 0x01u) == 0u) {
        return abort_to(s, index, sub, GARD_SDO_ABORT_LENGTH, resp);
    }
    code = begin_download(s, index, sub, &info, gard_co_get_u32(&req->data[4]));
    if (code != 0u) {
        return abort_to(s, index, sub, code, resp);
    }
    s->toggle = 0u;
    s->state = GARD_SDO_SERVER_DOWNLOAD;
    frame_start(s, resp, 0x60u, index, sub);
    return 1;
}

static int32_t download_segment(gard_sdo_server_t *s, const gard_hal_can_frame_t *req,
                                gard_hal_can_frame_t *resp)
{
    uint8_t cmd = req->data[0];
    uint8_t t = (uint8_t)((cmd >> 4) & 1u);
    uint32_t n = 7u - ((uint32_t)(cmd >> 1) & 7u);
    bool last = (cmd & 1u) != 0u;
    uint32_t code = 0u;
    if (t != s->toggle) {
        return abort_to(s, s->index, s->sub, GARD_SDO_ABORT_TOGGLE, resp);
    }
    if (n > s->total - s->offset || (last && s->offset + n != s->total)) {
        return abort_to(s, s->index, s->sub, GARD_SDO_ABORT_LENGTH, resp);
    }
    if (s->domain) {
        code = s->od.write(s->od.ctx, s->index, s->sub, s->offset, &req->data[1], n, s->total,
                           last);
    } else {
        memcpy(&s->value[s->offset], &req->data[1], n); /* total <= 4 (info.size) */
        if (last) {
            code = s->od.write(s->od.ctx, s->index, s->sub, 0u, s->value, s->total, s->total,
                               true);
        }
    }
    if (code != 0u) {
        return abort_to(s, s->index, s->sub, code, resp);
    }
    s->offset += n;
    memset(resp, 0, sizeof(*resp));
    resp->id = GARD_CO_COB_SDO_TX + s->node;
    resp->dlc = 8u;
    resp->data[0] = (uint8_t)(0x20u | ((uint32_t)t << 4));
    s->toggle = (uint8_t)(t ^ 1u);
    if (last) {
        s->state = GARD_SDO_SERVER_IDLE;
    }
    return 1;
}

/* ---- block download (CiA 301 7.2.4.3.9-14) ---------------------------------- */

/* CRC-16/XMODEM (polynomial 0x1021, initial 0), the block transfer's CRC. */
static uint16_t crc16(uint16_t crc, const uint8_t *p, uint32_t n)
{
    for (uint32_t i = 0u; i < n; i++) {
        crc = (uint16_t)(crc ^ ((uint16_t)p[i] << 8));
        for (uint32_t b = 0u; b < 8u; b++) {
            const uint32_t shifted = (uint32_t)crc << 1;
            crc = (uint16_t)((crc & 0x8000u) != 0u ? shifted ^ 0x1021u : shifted);
        }
    }
    return crc;
}

/* Initiate {0xC0 | cc << 2 | s << 1, index, sub, size}: the size must be
 * indicated (lengths are checked as for a segmented download). */
static int32_t initiate_block_download(gard_sdo_server_t *s, const gard_hal_can_frame_t *req,
                                       gard_hal_can_frame_t *resp)
{
    const uint8_t cmd = req->data[0];
    const uint16_t index = gard_co_get_u16(&req->data[1]);
    const uint8_t sub = req->data[3];
    gard_sdo_info_t info;
    uint32_t code;
    memset(&info, 0, sizeof(info));
    s->state = GARD_SDO_SERVER_IDLE;
    if ((cmd & 0x01u) != 0u) { /* cs = 1 (end) outside a transfer */
        return abort_to(s, index, sub, GARD_SDO_ABORT_COMMAND, resp);
    }
    code = s->od.info(s->od.ctx, index, sub, &info);
    if (code != 0u) {
        return abort_to(s, index, sub, code, resp);
    }
    if (info.writable == 0u) {
        return abort_to(s, index, sub, GARD_SDO_ABORT_READ_ONLY, resp);
    }
    if ((cmd & 0x02u) == 0u) {
        return abort_to(s, index, sub, GARD_SDO_ABORT_LENGTH, resp);
    }
    if (gard_co_get_u32(&req->data[4]) == 0u) {
        return abort_to(s, index, sub, GARD_SDO_ABORT_LENGTH, resp);
    }
    code = begin_download(s, index, sub, &info, gard_co_get_u32(&req->data[4]));
    if (code != 0u) {
        return abort_to(s, index, sub, code, resp);
    }
    s->seq = 0u;
    s->last_seen = 0u;
    s->crc_on = (uint8_t)((cmd >> 2) & 1u);
    s->crc = 0u;
    s->state = GARD_SDO_SERVER_BLOCK_DOWNLOAD;
    frame_start(s, resp, 0xA4u, index, sub); /* scs 5, sc = 1: we check CRCs */
    resp->data[4] = (uint8_t)GARD_SDO_BLOCK_SIZE;
    return 1;
}

/* A segment {c << 7 | seqno, 7 bytes}. In order: its bytes (at most what is
 * left of the indicated size) go to the object. Out of order: ignored; the
 * acknowledgement at the sub-block's end tells the client where to resume. */
static int32_t block_segment(gard_sdo_server_t *s, const gard_hal_can_frame_t *req,
                             gard_hal_can_frame_t *resp)
{
    const uint8_t seqno = (uint8_t)(req->data[0] & 0x7Fu);
    const bool last = (req->data[0] & 0x80u) != 0u;
    if (seqno == 0u) {
        return abort_to(s, s->index, s->sub, GARD_SDO_ABORT_COMMAND, resp);
    }
    if (seqno == (uint8_t)(s->seq + 1u) && s->last_seen == 0u) {
        const uint32_t left = s->total - s->offset;
        uint32_t code = 0u;
        /* the segment with the indicated size's last byte, and only it, is flagged last */
        if (left == 0u || last != (left <= 7u)) {
            return abort_to(s, s->index, s->sub, GARD_SDO_ABORT_LENGTH, resp);
        }
        const uint32_t n = left < 7u ? left : 7u;
        if (s->domain) {
            code = s->od.write(s->od.ctx, s->index, s->sub, s->offset, &req->data[1], n,
                               s->total, false);
        } else {
            memcpy(&s->value[s->offset], &req->data[1], n); /* total <= 4 (info.size) */
        }
        if (code != 0u) {
            return abort_to(s, s->index, s->sub, code, resp);
        }
        s->crc = crc16(s->crc, &req->data[1], n);
        s->offset += n;
        s->seq = seqno;
        s->last_seen = last ? 1u : 0u;
    }
    if (!last && seqno < (uint8_t)GARD_SDO_BLOCK_SIZE) {
        return 0; /* no answer inside a sub-block */
    }
    frame_start(s, resp, 0xA2u, 0u, 0u); /* block ack: last good seqno, next block size */
    resp->data[1] = s->seq;
    resp->data[2] = (uint8_t)GARD_SDO_BLOCK_SIZE;
    resp->data[3] = 0u;
    if (s->last_seen != 0u) {
        s->state = GARD_SDO_SERVER_BLOCK_END;
    }
    s->seq = 0u;
    return 1;
}

/* End {0xC1 | n << 2, crc}: n bytes of the last segment carried no data. */
static int32_t block_end(gard_sdo_server_t *s, const gard_hal_can_frame_t *req,
                         gard_hal_can_frame_t *resp)
{
    const uint8_t cmd = req->data[0];
    const uint32_t n = (uint32_t)(cmd >> 2) & 7u;
    const uint32_t in_last = s->total % 7u == 0u ? 7u : s->total % 7u;
    uint32_t code = 0u;
    if (7u - n != in_last || s->offset != s->total) {
        return abort_to(s, s->index, s->sub, GARD_SDO_ABORT_LENGTH, resp);
    }
    if (s->crc_on != 0u && gard_co_get_u16(&req->data[1]) != s->crc) {
        return abort_to(s, s->index, s->sub, GARD_SDO_ABORT_CRC, resp);
    }
    if (s->domain) {
        code = s->od.write(s->od.ctx, s->index, s->sub, s->total, &req->data[1], 0u, s->total,
                           true);
    } else {
        code = s->od.write(s->od.ctx, s->index, s->sub, 0u, s->value, s->total, s->total, true);
    }
    if (code != 0u) {
        return abort_to(s, s->index, s->sub, code, resp);
    }
    s->state = GARD_SDO_SERVER_IDLE;
    frame_start(s, resp, 0xA1u, 0u, 0u);
    resp->data[1] = resp->data[2] = resp->data[3] = 0u;
    return 1;
}

static int32_t initiate_upload(gard_sdo_server_t *s, const gard_hal_can_frame_t *req,
                               gard_hal_can_frame_t *resp)
{
    uint16_t index = gard_co_get_u16(&req->data[1]);
    uint8_t sub = req->data[3];
    gard_sdo_info_t info;
    uint32_t total = 0u, code;
    int whole = 0;
    memset(&info, 0, sizeof(info));
    s->state = GARD_SDO_SERVER_IDLE;
    code = s->od.info(s->od.ctx, index, sub, &info);
    if (code == 0u) {
        code = read_expedited(s, index, sub, &info, resp, &total, &whole);
    }
    if (code != 0u) {
        return abort_to(s, index, sub, code, resp);
    }
    if (whole) {
        return 1;
    }
    frame_start(s, resp, 0x41u, index, sub);
    gard_co_put_u32(&resp->data[4], total);
    s->index = index;
    s->sub = sub;
    s->total = total;
    s->offset = 0u;
    s->toggle = 0u;
    s->state = GARD_SDO_SERVER_UPLOAD;
    return 1;
}

static int32_t upload_segment(gard_sdo_server_t *s, const gard_hal_can_frame_t *req,
                              gard_hal_can_frame_t *resp)
{
    uint8_t t = (uint8_t)((req->data[0] >> 4) & 1u);
    uint8_t buf[7];
    uint32_t len = 0u, total = 0u, want, code;
    bool last;
    if (t != s->toggle) {
        return abort_to(s, s->index, s->sub, GARD_SDO_ABORT_TOGGLE, resp);
    }
    want = s->total - s->offset;
    want = (want > 7u) ? 7u : want;
    code = s->od.read(s->od.ctx, s->index, s->sub, s->offset, buf, want, &len, &total);
    if (code == 0u && (len != want || total != s->total)) {
        code = GARD_SDO_ABORT_GENERAL; /* the object changed under the transfer */
    }
    if (code != 0u) {
        return abort_to(s, s->index, s->sub, code, resp);
    }
    s->offset += len;
    last = s->offset >= s->total;
    memset(resp, 0, sizeof(*resp));
    resp->id = GARD_CO_COB_SDO_TX + s->node;
    resp->dlc = 8u;
    resp->data[0] = (uint8_t)(((uint32_t)t << 4) | ((7u - len) << 1) | (last ? 1u : 0u));
    memcpy(&resp->data[1], buf, len);
    s->toggle = (uint8_t)(t ^ 1u);
    if (last) {
        s->state = GARD_SDO_SERVER_IDLE;
    }
    return 1;
}

/* A client abort (or an NMT reset) ends an unfinished download: the streamed
 * object drops it. */
static void drop_transfer(gard_sdo_server_t *s)
{
    if (s->state != GARD_SDO_SERVER_IDLE && s->state != GARD_SDO_SERVER_UPLOAD && s->domain) {
        /* the aborted stream discards its data; no one to answer */
        (void)s->od.write(s->od.ctx, s->index, s->sub, s->offset, NULL, 0u, 0u, true);
    }
    s->state = GARD_SDO_SERVER_IDLE;
}

void gard_sdo_server_reset(gard_sdo_server_t *s)
{
    if (s != NULL) {
        drop_transfer(s);
    }
}

/* A request outside a transfer. */
static int32_t on_idle_frame(gard_sdo_server_t *s, const gard_hal_can_frame_t *req,
                             gard_hal_can_frame_t *resp)
{
    if (req->dlc < 8u) {
        return abort_to(s, 0u, 0u, GARD_SDO_ABORT_COMMAND, resp);
    }
    switch (req->data[0] >> 5) {
    case 1u:
        return initiate_download(s, req, resp);
    case 2u:
        return initiate_upload(s, req, resp);
    case 6u:
        return initiate_block_download(s, req, resp);
    case 4u: /* a client abort with nothing open: no response */
        return 0;
    case 0u:
    case 3u: /* a segment without a transfer */
        return abort_to(s, 0u, 0u, GARD_SDO_ABORT_COMMAND, resp);
    default: /* block upload, unknown */
        return abort_to(s, gard_co_get_u16(&req->data[1]), req->data[3], GARD_SDO_ABORT_COMMAND,
                        resp);
    }
}

/* The frame is the open transfer's next step (its kind decided by the
 * command specifier; its toggle, sequence number and length are then the
 * transfer's business). */
static bool belongs(const gard_sdo_server_t *s, uint8_t cmd)
{
    switch (s->state) {
    case GARD_SDO_SERVER_DOWNLOAD:
        return (cmd & 0xE0u) == 0x00u;
    case GARD_SDO_SERVER_UPLOAD:
        return (cmd & 0xE0u) == 0x60u;
    case GARD_SDO_SERVER_BLOCK_DOWNLOAD: {
        const uint8_t seqno = (uint8_t)(cmd & 0x7Fu);
        return seqno >= 1u && seqno <= (uint8_t)GARD_SDO_BLOCK_SIZE;
    }
    case GARD_SDO_SERVER_BLOCK_END:
        return (cmd & 0xE3u) == 0xC1u;
    default:
        return false;
    }
}

/* An expedited request the object dictionary wants answered even now. */
static int32_t serve_urgent(gard_sdo_server_t *s, const gard_hal_can_frame_t *req,
                            gard_hal_can_frame_t *resp)
{
    const uint8_t cmd = req->data[0];
    const uint16_t index = gard_co_get_u16(&req->data[1]);
    const uint8_t sub = req->data[3];
    const bool write = (cmd & 0xE2u) == 0x22u; /* ccs 1, e = 1 */
    const bool read = (cmd & 0xE0u) == 0x40u;  /* ccs 2         */
    gard_sdo_info_t info;
    uint32_t code, total = 0u;
    int whole = 0;
    if (s->od.urgent == NULL || !(write || read) ||
        s->od.urgent(s->od.ctx, index, sub, write ? &req->data[4] : NULL,
                     write ? expedited_len(cmd) : 0u) == 0u) {
        return 0;
    }
    memset(&info, 0, sizeof(info));
    code = s->od.info(s->od.ctx, index, sub, &info);
    if (code == 0u) {
        code = write ? write_expedited(s, req, &info, resp)
                     : read_expedited(s, index, sub, &info, resp, &total, &whole);
    }
    if (code == 0u && read && !whole) {
        code = GARD_SDO_ABORT_STATE; /* a segmented upload waits for the open transfer */
    }
    if (code != 0u) {
        (void)gard_sdo_server_abort_frame(s, index, sub, code, resp); /* the open one goes on; fails only on NULL */
    }
    s->urgent++;
    return 1;
}

/* A frame while a transfer is open: its own frames advance it (and only
 * progress re-arms its timeout), a client abort naming it ends it, urgent
 * expedited requests are answered beside it, the rest is ignored. */
static int32_t on_transfer_frame(gard_sdo_server_t *s, const gard_hal_can_frame_t *req,
                                 uint64_t now_us, gard_hal_can_frame_t *resp)
{
    const uint8_t cmd = req->data[0];
    if (req->dlc >= 8u && cmd == 0x80u) {
        const uint16_t index = gard_co_get_u16(&req->data[1]);
        const uint8_t sub = req->data[3];
        if ((index == s->index && sub == s->sub) || (index == 0u && sub == 0u)) {
            drop_transfer(s);
            return 0;
        }
    } else if (req->dlc >= 8u && belongs(s, cmd)) {
        const gard_sdo_server_state_t state = s->state;
        const uint32_t offset = s->offset;
        int32_t r;
        switch (state) {
        case GARD_SDO_SERVER_DOWNLOAD: r = download_segment(s, req, resp); break;
        case GARD_SDO_SERVER_UPLOAD: r = upload_segment(s, req, resp); break;
        case GARD_SDO_SERVER_BLOCK_DOWNLOAD: r = block_segment(s, req, resp); break;
        default: r = block_end(s, req, resp); break;
        }
        if (s->state != state || s->offset != offset) {
            s->last_us = now_us;
        }
        return r;
    } else if (req->dlc >= 8u && serve_urgent(s, req, resp) == 1) {
        return 1;
    }
    s->ignored++;
    return 0;
}

int32_t gard_sdo_server_on_frame(gard_sdo_server_t *s, const gard_hal_can_frame_t *req,
                                 uint64_t now_us, gard_hal_can_frame_t *resp)
{
    int32_t r;
    if (s == NULL || req == NULL || resp == NULL) {
        return GARD_EINVAL;
    }
    if (req->id != GARD_CO_COB_SDO_RX + s->node) {
        return 0;
    }
    if (s->state != GARD_SDO_SERVER_IDLE) {
        return on_transfer_frame(s, req, now_us, resp);
    }
    r = on_idle_frame(s, req, resp);
    if (s->state != GARD_SDO_SERVER_IDLE) {
        s->last_us = now_us; /* a transfer opened: its timeout starts */
    }
    return r;
}

int32_t gard_sdo_server_poll(gard_sdo_server_t *s, uint64_t now_us, gard_hal_can_frame_t *resp)
{
    if (s == NULL || resp == NULL) {
        return GARD_EINVAL;
    }
    if (s->state == GARD_SDO_SERVER_IDLE ||
        gard_fw_elapsed_us(now_us, s->last_us) <= s->timeout_us) {
        return 0;
    }
    return abort_to(s, s->index, s->sub, GARD_SDO_ABORT_TIMEOUT, resp);
}
