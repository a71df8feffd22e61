/* canopen.c - CiA 301 frames and the expedited SDO client (gard_canopen.h). */
#include "gard_canopen.h"

#include <string.h>

uint16_t gard_co_get_u16(const uint8_t *p)
{
    if (p == NULL) {
        return 0u;
    }
    return (uint16_t)((uint16_t)p[0] | (uint16_t)((uint16_t)p[1] << 8));
}

uint32_t gard_co_get_u32(const uint8_t *p)
{
    if (p == NULL) {
        return 0u;
    }
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) |
           ((uint32_t)p[3] << 24);
}

void gard_co_put_u16(uint8_t *p, uint16_t v)
{
    if (p == NULL) {
        return;
    }
    p[0] = (uint8_t)(v & 0xFFu);
    p[1] = (uint8_t)(v >> 8);
}

void gard_co_put_u32(uint8_t *p, uint32_t v)
{
    if (p == NULL) {
        return;
    }
    p[0] = (uint8_t)(v & 0xFFu);
    p[1] = (uint8_t)((v >> 8) & 0xFFu);
    p[2] = (uint8_t)((v >> 16) & 0xFFu);
    p[3] = (uint8_t)(v >> 24);
}

bool gard_co_node_valid(uint8_t node)
{
    return node >= 1u && node <= 127u;
}

static void frame_clear(gard_hal_can_frame_t *f, uint32_t id, uint8_t dlc)
{
    memset(f, 0, sizeof(*f));
    f->id = id;
    f->dlc = dlc;
}

gard_status_t gard_co_nmt(gard_hal_can_frame_t *f, uint8_t command, uint8_t node)
{
    if (f == NULL || node > 127u) {
        return GARD_EINVAL;
    }
    if (command != GARD_CO_NMT_START && command != GARD_CO_NMT_STOP &&
        command != GARD_CO_NMT_PREOPERATIONAL && command != GARD_CO_NMT_RESET_NODE &&
        command != GARD_CO_NMT_RESET_COMM) {
        return GARD_EINVAL;
    }
    frame_clear(f, GARD_CO_COB_NMT, 2u);
    f->data[0] = command;
    f->data[1] = node;
    return GARD_OK;
}

gard_status_t gard_co_sync(gard_hal_can_frame_t *f)
{
    if (f == NULL) {
        return GARD_EINVAL;
    }
    frame_clear(f, GARD_CO_COB_SYNC, 0u);
    return GARD_OK;
}

gard_status_t gard_co_heartbeat(gard_hal_can_frame_t *f, uint8_t node, uint8_t state)
{
    if (f == NULL || !gard_co_node_valid(node)) {
        return GARD_EINVAL;
    }
    frame_clear(f, GARD_CO_COB_HEARTBEAT + node, 1u);
    f->data[0] = state;
    return GARD_OK;
}

static void sdo_header(gard_hal_can_frame_t *f, uint8_t node, uint8_t cmd, uint16_t index,
                       uint8_t sub)
{
    frame_clear(f, GARD_CO_COB_SDO_RX + node, 8u);
    f->data[0] = cmd;
    gard_co_put_u16(&f->data[1], index);
    f->data[3] = sub;
}

gard_status_t gard_co_sdo_download_request(gard_hal_can_frame_t *f, uint8_t node,
                                              uint16_t index, uint8_t sub,
                                              uint32_t value, uint8_t size)
{
    uint8_t i;
    if (f == NULL || !gard_co_node_valid(node) || size == 0u || size > 4u) {
        return GARD_EINVAL;
    }
    if (size < 4u && (value >> (8u * size)) != 0u) {
        return GARD_EINVAL;
    }
    /* ccs = 1, n = 4 - size, e = 1, s = 1 (CiA 301 7.2.4.3.3) */
    sdo_header(f, node, (uint8_t)(0x23u | (uint8_t)((4u - size) << 2)), index, sub);
    for (i = 0u; i < size; i++) {
        f->data[4u + i] = (uint8_t)((value >> (8u * i)) & 0xFFu);
    }
    return GARD_OK;
}

gard_status_t gard_co_sdo_upload_request(gard_hal_can_frame_t *f, uint8_t node,
                                            uint16_t index, uint8_t sub)
{
    if (f == NULL || !gard_co_node_valid(node)) {
        return GARD_EINVAL;
    }
    sdo_header(f, node, 0x40u, index, sub);
    return GARD_OK;
}

gard_status_t gard_co_sdo_abort(gard_hal_can_frame_t *f, uint8_t node, uint16_t index,
                                   uint8_t sub, uint32_t code)
{
    if (f == NULL || !gard_co_node_valid(node)) {
        return GARD_EINVAL;
    }
    sdo_header(f, node, 0x80u, index, sub);
    gard_co_put_u32(&f->data[4], code);
    return GARD_OK;
}

gard_status_t gard_co_emcy_parse(const gard_hal_can_frame_t *f, gard_co_emcy_t *out)
{
    uint8_t i;
    if (f == NULL || out == NULL) {
        return GARD_EINVAL;
    }
    if (f->id <= GARD_CO_COB_EMCY || f->id > GARD_CO_COB_EMCY + 127u || f->dlc < 3u ||
        f->dlc > GARD_HAL_CAN_MAX_DLC) {
        return GARD_EIO;
    }
    out->node = (uint8_t)(f->id - GARD_CO_COB_EMCY);
    out->error_code = gard_co_get_u16(&f->data[0]);
    out->error_register = f->data[2];
    for (i = 0u; i < 5u; i++) {
        out->vendor[i] = (uint8_t)((3u + i < f->dlc) ? f->data[3u + i] : 0u);
    }
    return GARD_OK;
}

/* --------------------------------------------------------------------- */

gard_status_t gard_fw_sdo_init(gard_fw_sdo_t *sdo, uint8_t node, uint32_t timeout_us)
{
    if (sdo == NULL || !gard_co_node_valid(node) || timeout_us == 0u) {
        return GARD_EINVAL;
    }
    memset(sdo, 0, sizeof(*sdo));
    sdo->node = node;
    sdo->timeout_us = timeout_us;
    sdo->state = GARD_FW_SDO_IDLE;
    return GARD_OK;
}

static void sdo_begin(gard_fw_sdo_t *sdo, bool upload, uint16_t index, uint8_t sub,
                      uint32_t value, uint8_t size, uint64_t now_us)
{
    sdo->state = GARD_FW_SDO_BUSY;
    sdo->upload = upload;
    sdo->index = index;
    sdo->sub = sub;
    sdo->value = value;
    sdo->size = size;
    sdo->deadline_us = now_us + sdo->timeout_us;
    sdo->error = GARD_OK;
    sdo->abort_code = 0u;
}

gard_status_t gard_fw_sdo_download(gard_fw_sdo_t *sdo, uint16_t index, uint8_t sub,
                                      uint32_t value, uint8_t size, uint64_t now_us,
                                      gard_hal_can_frame_t *request)
{
    gard_hal_can_frame_t f;
    gard_status_t st;
    if (sdo == NULL || request == NULL) {
        return GARD_EINVAL;
    }
    if (sdo->state == GARD_FW_SDO_BUSY) {
        return GARD_ESTATE;
    }
    st = gard_co_sdo_download_request(&f, sdo->node, index, sub, value, size);
    if (st != GARD_OK) {
        return st;
    }
    sdo_begin(sdo, false, index, sub, value, size, now_us);
    *request = f;
    return GARD_OK;
}

gard_status_t gard_fw_sdo_upload(gard_fw_sdo_t *sdo, uint16_t index, uint8_t sub,
                                    uint64_t now_us, gard_hal_can_frame_t *request)
{
    gard_hal_can_frame_t f;
    gard_status_t st;
    if (sdo == NULL || request == NULL) {
        return GARD_EINVAL;
    }
    if (sdo->state == GARD_FW_SDO_BUSY) {
        return GARD_ESTATE;
    }
    st = gard_co_sdo_upload_request(&f, sdo->node, index, sub);
    if (st != GARD_OK) {
        return st;
    }
    sdo_begin(sdo, true, index, sub, 0u, 0u, now_us);
    *request = f;
    return GARD_OK;
}

static void sdo_fail(gard_fw_sdo_t *sdo, gard_status_t err, uint32_t code)
{
    sdo->state = GARD_FW_SDO_ERROR;
    sdo->error = err;
    sdo->abort_code = code;
}

int32_t gard_fw_sdo_on_frame(gard_fw_sdo_t *sdo, const gard_hal_can_frame_t *f,
                             gard_hal_can_frame_t *abort_out, uint8_t *abort_len)
{
    uint8_t cmd;
    uint16_t index;
    uint8_t sub;
    if (sdo == NULL || f == NULL) {
        return GARD_EINVAL;
    }
    if (abort_len != NULL) {
        *abort_len = 0u;
    }
    if (f->id != GARD_CO_COB_SDO_TX + sdo->node || sdo->state != GARD_FW_SDO_BUSY) {
        return 0;
    }
    if (f->dlc < 8u || f->dlc > GARD_HAL_CAN_MAX_DLC) {
        /* CiA 301 SDO frames are always 8 bytes; a short one is garbage. */
        sdo_fail(sdo, GARD_EIO, GARD_SDO_ABORT_COMMAND);
        if (abort_out != NULL && abort_len != NULL &&
            gard_co_sdo_abort(abort_out, sdo->node, sdo->index, sdo->sub,
                              GARD_SDO_ABORT_COMMAND) == GARD_OK) {
            *abort_len = 1u;
        }
        return 1;
    }
    cmd = f->data[0];
    index = gard_co_get_u16(&f->data[1]);
    sub = f->data[3];

    if (cmd == 0x80u) { /* server abort: it names the transfer it aborts */
        sdo_fail(sdo, GARD_EIO, gard_co_get_u32(&f->data[4]));
        return 1;
    }
    if (index == sdo->index && sub == sdo->sub) {
        if (!sdo->upload && cmd == 0x60u) { /* scs = 3: download response */
            sdo->state = GARD_FW_SDO_DONE;
            return 1;
        }
        if (sdo->upload && (cmd & 0xE3u) == 0x43u) { /* scs = 2, e = 1, s = 1 */
            uint8_t n = (uint8_t)((cmd >> 2) & 0x3u);
            uint8_t size = (uint8_t)(4u - n);
            uint32_t v = gard_co_get_u32(&f->data[4]);
            if (size < 4u) {
                v &= (1u << (8u * size)) - 1u;
            }
            sdo->value = v;
            sdo->size = size;
            sdo->state = GARD_FW_SDO_DONE;
            return 1;
        }
        if (sdo->upload && (cmd & 0xE3u) == 0x42u) { /* expedited, size not indicated */
            sdo->value = gard_co_get_u32(&f->data[4]);
            sdo->size = 4u;
            sdo->state = GARD_FW_SDO_DONE;
            return 1;
        }
    }
    /* Wrong object, segmented transfer or unknown specifier: abort it. */
    sdo_fail(sdo, GARD_EIO, GARD_SDO_ABORT_COMMAND);
    if (abort_out != NULL && abort_len != NULL &&
        gard_co_sdo_abort(abort_out, sdo->node, sdo->index, sdo->sub,
                          GARD_SDO_ABORT_COMMAND) == GARD_OK) {
        *abort_len = 1u;
    }
    return 1;
}

int32_t gard_fw_sdo_poll(gard_fw_sdo_t *sdo, uint64_t now_us, gard_hal_can_frame_t *abort_out)
{
    if (sdo == NULL || abort_out == NULL) {
        return GARD_EINVAL;
    }
    if (sdo->state != GARD_FW_SDO_BUSY || now_us < sdo->deadline_us) {
        return 0;
    }
    sdo_fail(sdo, GARD_ETIMEOUT, GARD_SDO_ABORT_TIMEOUT);
    (void)gard_co_sdo_abort(abort_out, sdo->node, sdo->index, sdo->sub, GARD_SDO_ABORT_TIMEOUT); /* abort_out checked above */
    return 1;
}
