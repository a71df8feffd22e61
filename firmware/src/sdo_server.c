/* sdo_server.c - CiA 301 SDO server, expedited + segmented (gard_sdo_server.h). */
#include "gard_sdo_server.h"

#include <string.h>

#include "gard_canopen.h"

gard_fw_status_t gard_sdo_server_init(gard_sdo_server_t *s, uint8_t node, uint32_t timeout_us,
                                      const gard_sdo_od_t *od)
{
    if (s == NULL || od == NULL || !gard_co_node_valid(node) || timeout_us == 0u ||
        od->info == NULL || od->read == NULL || od->write == NULL) {
        return GARD_FW_EINVAL;
    }
    memset(s, 0, sizeof(*s));
    s->node = node;
    s->timeout_us = timeout_us;
    s->od = *od;
    s->state = GARD_SDO_SERVER_IDLE;
    return GARD_FW_OK;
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

gard_fw_status_t gard_sdo_server_abort_frame(const gard_sdo_server_t *s, uint16_t index,
                                             uint8_t sub, uint32_t code,
                                             gard_hal_can_frame_t *resp)
{
    if (s == NULL || resp == NULL) {
        return GARD_FW_EINVAL;
    }
    frame_start(s, resp, 0x80u, index, sub);
    gard_co_put_u32(&resp->data[4], code);
    return GARD_FW_OK;
}

static int32_t abort_to(gard_sdo_server_t *s, uint16_t index, uint8_t sub, uint32_t code,
                        gard_hal_can_frame_t *resp)
{
    (void)gard_sdo_server_abort_frame(s, index, sub, code, resp);
    if (s->state == GARD_SDO_SERVER_DOWNLOAD && s->domain) {
        /* tell a streamed object its transfer died (it discards the data) */
        (void)s->od.write(s->od.ctx, s->index, s->sub, s->offset, NULL, 0u, 0u, true);
    }
    s->state = GARD_SDO_SERVER_IDLE;
    s->aborts++;
    s->last_abort = code;
    return 1;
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
        uint32_t n = ((cmd & 0x01u) != 0u) ? 4u - ((uint32_t)(cmd >> 2) & 3u) : 4u;
        if (info.size != 0u && n != info.size) {
            return abort_to(s, index, sub, GARD_SDO_ABORT_LENGTH, resp);
        }
        if (info.size == 0u) { /* a DOMAIN written in one frame */
            code = s->od.write(s->od.ctx, index, sub, 0u, NULL, 0u, n, false);
            if (code == 0u) {
                code = s->od.write(s->od.ctx, index, sub, 0u, &req->data[4], n, n, true);
            }
        } else {
            code = s->od.write(s->od.ctx, index, sub, 0u, &req->data[4], n, n, true);
        }
        if (code != 0u) {
            return abort_to(s, index, sub, code, resp);
        }
        frame_start(s, resp, 0x60u, index, sub);
        return 1;
    }
    /* segmented: the size must be indicated (we check lengths) */
    if ((cmd & 0x01u) == 0u) {
        return abort_to(s, index, sub, GARD_SDO_ABORT_LENGTH, resp);
    }
    s->total = gard_co_get_u32(&req->data[4]);
    if (info.size != 0u && s->total != info.size) {
        return abort_to(s, index, sub, GARD_SDO_ABORT_LENGTH, resp);
    }
    s->domain = info.size == 0u;
    if (s->domain) {
        code = s->od.write(s->od.ctx, index, sub, 0u, NULL, 0u, s->total, false);
        if (code != 0u) {
            return abort_to(s, index, sub, code, resp);
        }
    }
    s->index = index;
    s->sub = sub;
    s->offset = 0u;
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
    if (s->state != GARD_SDO_SERVER_DOWNLOAD) {
        return abort_to(s, 0u, 0u, GARD_SDO_ABORT_COMMAND, resp);
    }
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

static int32_t initiate_upload(gard_sdo_server_t *s, const gard_hal_can_frame_t *req,
                               gard_hal_can_frame_t *resp)
{
    uint16_t index = gard_co_get_u16(&req->data[1]);
    uint8_t sub = req->data[3];
    gard_sdo_info_t info;
    uint8_t buf[4];
    uint32_t len = 0u, total = 0u, code;
    memset(&info, 0, sizeof(info));
    s->state = GARD_SDO_SERVER_IDLE;
    code = s->od.info(s->od.ctx, index, sub, &info);
    if (code != 0u) {
        return abort_to(s, index, sub, code, resp);
    }
    if (info.readable == 0u) {
        return abort_to(s, index, sub, GARD_SDO_ABORT_WRITE_ONLY, resp);
    }
    code = s->od.read(s->od.ctx, index, sub, 0u, buf, 4u, &len, &total);
    if (code != 0u) {
        return abort_to(s, index, sub, code, resp);
    }
    if (total <= 4u && total > 0u && len == total) {
        frame_start(s, resp, (uint8_t)(0x43u | ((4u - total) << 2)), index, sub);
        memcpy(&resp->data[4], buf, total);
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
    if (s->state != GARD_SDO_SERVER_UPLOAD) {
        return abort_to(s, 0u, 0u, GARD_SDO_ABORT_COMMAND, resp);
    }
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

int32_t gard_sdo_server_on_frame(gard_sdo_server_t *s, const gard_hal_can_frame_t *req,
                                 uint64_t now_us, gard_hal_can_frame_t *resp)
{
    uint8_t ccs;
    if (s == NULL || req == NULL || resp == NULL) {
        return GARD_FW_EINVAL;
    }
    if (req->id != GARD_CO_COB_SDO_RX + s->node) {
        return 0;
    }
    s->last_us = now_us;
    if (req->dlc < 8u) {
        return abort_to(s, 0u, 0u, GARD_SDO_ABORT_COMMAND, resp);
    }
    ccs = (uint8_t)(req->data[0] >> 5);
    switch (ccs) {
    case 0u:
        return download_segment(s, req, resp);
    case 1u:
        if (s->state == GARD_SDO_SERVER_DOWNLOAD && s->domain) {
            (void)s->od.write(s->od.ctx, s->index, s->sub, s->offset, NULL, 0u, 0u, true);
        }
        s->state = GARD_SDO_SERVER_IDLE;
        return initiate_download(s, req, resp);
    case 2u:
        if (s->state == GARD_SDO_SERVER_DOWNLOAD && s->domain) {
            (void)s->od.write(s->od.ctx, s->index, s->sub, s->offset, NULL, 0u, 0u, true);
        }
        s->state = GARD_SDO_SERVER_IDLE;
        return initiate_upload(s, req, resp);
    case 3u:
        return upload_segment(s, req, resp);
    case 4u: /* abort from the client: no response */
        if (s->state == GARD_SDO_SERVER_DOWNLOAD && s->domain) {
            (void)s->od.write(s->od.ctx, s->index, s->sub, s->offset, NULL, 0u, 0u, true);
        }
        s->state = GARD_SDO_SERVER_IDLE;
        return 0;
    default:
        return abort_to(s, gard_co_get_u16(&req->data[1]), req->data[3], GARD_SDO_ABORT_COMMAND,
                        resp);
    }
}

int32_t gard_sdo_server_poll(gard_sdo_server_t *s, uint64_t now_us, gard_hal_can_frame_t *resp)
{
    if (s == NULL || resp == NULL) {
        return GARD_FW_EINVAL;
    }
    if (s->state == GARD_SDO_SERVER_IDLE ||
        gard_fw_elapsed_us(now_us, s->last_us) <= s->timeout_us) {
        return 0;
    }
    return abort_to(s, s->index, s->sub, GARD_SDO_ABORT_TIMEOUT, resp);
}
