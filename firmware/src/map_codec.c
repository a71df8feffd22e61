/* map_codec.c - row run-length map encoding and CRC32 (gard_map_codec.h). */
#include "gard_map_codec.h"

#include <string.h>

#define MAX_TILES_X ((GARD_MAP_CODEC_MAX_WIDTH + GARD_TILE - 1u) / GARD_TILE)

uint32_t gard_crc32(uint32_t crc, const uint8_t *p, size_t n)
{
    size_t i;
    if (p == NULL) {
        return crc;
    }
    crc = ~crc;
    for (i = 0u; i < n; i++) {
        uint8_t k;
        crc ^= p[i];
        for (k = 0u; k < 8u; k++) {
            crc = (crc >> 1) ^ (0xEDB88320u & (0u - (crc & 1u)));
        }
    }
    return ~crc;
}

/* ---- decoder ---------------------------------------------------------- */

typedef struct dec {
    const uint8_t *p;
    size_t n, pos;
    uint32_t width, height;
    uint32_t y;          /* next row to decode */
    uint32_t empty_left; /* rows of the current empty group still to come */
} dec_t;

typedef void (*run_fn)(void *ctx, uint32_t y, uint32_t x0, uint32_t x1);

static int read_varint(dec_t *d, uint32_t *v)
{
    uint32_t out = 0u;
    uint32_t k;
    for (k = 0u; k < 3u; k++) {
        uint8_t b;
        if (d->pos >= d->n) {
            return -1;
        }
        b = d->p[d->pos++];
        out |= (uint32_t)(b & 0x7Fu) << (7u * k);
        if ((b & 0x80u) == 0u) {
            *v = out;
            return 0;
        }
    }
    return -1; /* longer than 3 bytes */
}

/* Decode row d->y, calling fn for each run. 0 ok, -1 malformed. */
static int dec_row(dec_t *d, run_fn fn, void *ctx)
{
    uint32_t n, k, end = 0u;
    if (d->y >= d->height) {
        return -1;
    }
    if (d->empty_left > 0u) {
        d->empty_left--;
        d->y++;
        return 0;
    }
    if (read_varint(d, &n) != 0) {
        return -1;
    }
    if (n == 0u) {
        uint32_t e;
        if (read_varint(d, &e) != 0 || e > d->height - d->y - 1u) {
            return -1;
        }
        d->empty_left = e;
        d->y++;
        return 0;
    }
    if (n > (d->width + 1u) / 2u) {
        return -1;
    }
    for (k = 0u; k < n; k++) {
        uint32_t gap, len, x0;
        if (read_varint(d, &gap) != 0 || read_varint(d, &len) != 0) {
            return -1;
        }
        if (len == 0u || (k > 0u && gap == 0u)) {
            return -1;
        }
        x0 = end + gap; /* < 2^22: no overflow */
        if (x0 > d->width || len > d->width - x0) {
            return -1;
        }
        end = x0 + len;
        if (fn != NULL) {
            fn(ctx, d->y, x0, end);
        }
    }
    d->y++;
    return 0;
}

/* Per-tile-row classification: cells covered per tile in the current row,
 * tiles touched, rows that cover a tile fully. */
typedef struct cls {
    uint32_t tiles_x, width;
    uint8_t cover[MAX_TILES_X];
    uint8_t any[MAX_TILES_X];
    uint8_t full[MAX_TILES_X];
} cls_t;

static uint32_t tile_w(const cls_t *c, uint32_t tx)
{
    uint32_t x0 = tx * GARD_TILE;
    return (c->width - x0 < GARD_TILE) ? c->width - x0 : GARD_TILE;
}

static void cls_run(void *ctx, uint32_t y, uint32_t x0, uint32_t x1)
{
    cls_t *c = (cls_t *)ctx;
    uint32_t x = x0;
    (void)y;
    while (x < x1) {
        uint32_t tx = x / GARD_TILE;
        uint32_t te = (tx + 1u) * GARD_TILE;
        uint32_t e = (x1 < te) ? x1 : te;
        c->cover[tx] = (uint8_t)(c->cover[tx] + (e - x));
        x = e;
    }
}

/* Classify the (up to 32) rows of tile row ty. 0 ok, -1 malformed. */
static int cls_tile_row(dec_t *d, cls_t *c, uint32_t ty, uint32_t *rows_out)
{
    uint32_t r, tx;
    uint32_t y0 = ty * GARD_TILE;
    uint32_t rows = (d->height - y0 < GARD_TILE) ? d->height - y0 : GARD_TILE;
    memset(c->any, 0, c->tiles_x);
    memset(c->full, 0, c->tiles_x);
    /* cppcheck 2.10 misjudges rows as < 1 here (it is 1..32). */
    // cppcheck-suppress knownConditionTrueFalse
    for (r = 0u; r < rows; r++) {
        memset(c->cover, 0, c->tiles_x);
        if (dec_row(d, cls_run, c) != 0) {
            return -1;
        }
        for (tx = 0u; tx < c->tiles_x; tx++) {
            if (c->cover[tx] != 0u) {
                c->any[tx] = 1u;
                if (c->cover[tx] == tile_w(c, tx)) {
                    c->full[tx]++;
                }
            }
        }
    }
    *rows_out = rows;
    return 0;
}

static gard_status_t dec_start(dec_t *d, const uint8_t *data, size_t len, uint32_t width,
                                  uint32_t height)
{
    if (data == NULL) {
        return GARD_EINVAL;
    }
    if (width == 0u || height == 0u || width > (uint32_t)GARD_GRID_MAX_SIDE ||
        height > (uint32_t)GARD_GRID_MAX_SIDE) {
        return GARD_ERANGE;
    }
    if (width > GARD_MAP_CODEC_MAX_WIDTH) {
        return GARD_ENOMEM;
    }
    if (len < 1u || data[0] != GARD_MAP_CODEC_FORMAT_RLE) {
        return GARD_EINVAL;
    }
    memset(d, 0, sizeof(*d));
    d->p = data;
    d->n = len;
    d->pos = 1u;
    d->width = width;
    d->height = height;
    return GARD_OK;
}

gard_status_t gard_map_codec_check(const uint8_t *data, size_t len, uint32_t width,
                                      uint32_t height, uint32_t *mixed_tiles)
{
    dec_t d;
    cls_t c;
    uint32_t ty, tx, tiles_y, mixed = 0u;
    gard_status_t st = dec_start(&d, data, len, width, height);
    if (st != GARD_OK) {
        return st;
    }
    c.width = width;
    c.tiles_x = (width + GARD_TILE - 1u) / GARD_TILE;
    tiles_y = (height + GARD_TILE - 1u) / GARD_TILE;
    for (ty = 0u; ty < tiles_y; ty++) {
        uint32_t rows = 0u;
        if (cls_tile_row(&d, &c, ty, &rows) != 0) {
            return GARD_EINVAL;
        }
        for (tx = 0u; tx < c.tiles_x; tx++) {
            if (c.any[tx] != 0u && c.full[tx] != rows) {
                mixed++;
            }
        }
    }
    if (d.pos != d.n || d.empty_left != 0u) {
        return GARD_EINVAL;
    }
    if (mixed_tiles != NULL) {
        *mixed_tiles = mixed;
    }
    return GARD_OK;
}

static int span_row(const gard_grid_shape_t *s, int32_t y, int32_t *x0, int32_t *x1)
{
    if (y != s->y0) {
        return 0;
    }
    *x0 = (int32_t)s->p[0];
    *x1 = (int32_t)s->p[1];
    return 1;
}

static int one_shape(const void *ctx, size_t i, gard_grid_shape_t *out)
{
    if (i != 0u) {
        return 0;
    }
    *out = *(const gard_grid_shape_t *)ctx;
    return 1;
}

typedef struct paint_ctx {
    gard_map_t *map;
    int failed;
} paint_ctx_t;

static void paint_run(void *ctx, uint32_t y, uint32_t x0, uint32_t x1)
{
    paint_ctx_t *pc = (paint_ctx_t *)ctx;
    gard_grid_shape_t s;
    memset(&s, 0, sizeof(s));
    s.span = span_row;
    s.p[0] = (float)x0;
    s.p[1] = (float)x1;
    s.y0 = (int32_t)y;
    s.y1 = (int32_t)y + 1;
    if (gard_grid_paint(&pc->map->grid, one_shape, &s, 1u, 1u, NULL) != GARD_OK) {
        pc->failed = 1;
    }
}

gard_status_t gard_map_codec_apply(gard_map_t *map, const uint8_t *data, size_t len)
{
    dec_t d;
    cls_t c;
    paint_ctx_t pc;
    uint32_t ty, tx, tiles_y, mixed = 0u;
    gard_status_t st;
    if (map == NULL || map->grid.index == NULL || map->grid.bits != 1u) {
        return GARD_EINVAL;
    }
    st = gard_map_codec_check(data, len, map->grid.width, map->grid.height, &mixed);
    if (st != GARD_OK) {
        return st;
    }
    if (mixed > (uint32_t)(map->grid.slots - map->grid.used)) {
        return GARD_ENOMEM;
    }
    /* the stream passed gard_map_codec_check above: the decoding steps
     * below cannot fail, and fill_tile fails only for a tile outside the
     * grid, which the check excluded */
    (void)dec_start(&d, data, len, map->grid.width, map->grid.height);
    c.width = map->grid.width;
    c.tiles_x = map->grid.tiles_x;
    tiles_y = map->grid.tiles_y;
    pc.map = map;
    pc.failed = 0;
    for (ty = 0u; ty < tiles_y; ty++) {
        dec_t mark = d;
        uint32_t rows = 0u, r;
        (void)cls_tile_row(&d, &c, ty, &rows);
        for (tx = 0u; tx < c.tiles_x; tx++) {
            if (c.any[tx] != 0u && c.full[tx] == rows) {
                (void)gard_grid_fill_tile(&map->grid, tx, ty, 1u);
            }
        }
        d = mark;
        for (r = 0u; r < rows; r++) {
            (void)dec_row(&d, paint_run, &pc);
        }
    }
    return pc.failed ? GARD_ENOMEM : GARD_OK;
}

/* ---- encoder ---------------------------------------------------------- */

typedef struct enc {
    uint8_t *out;
    size_t cap, len;
    int full;
} enc_t;

static void put_varint(enc_t *e, uint32_t v)
{
    do {
        uint8_t b = (uint8_t)(v & 0x7Fu);
        v >>= 7;
        if (v != 0u) {
            b = (uint8_t)(b | 0x80u);
        }
        if (e->len >= e->cap) {
            e->full = 1;
            return;
        }
        e->out[e->len++] = b;
    } while (v != 0u);
}

static uint32_t row_runs(const gard_grid_t *g, uint32_t y, enc_t *e)
{
    uint32_t x = 0u, n = 0u, end = 0u;
    while (x < g->width) {
        uint32_t x0;
        while (x < g->width && gard_grid_get(g, (int32_t)x, (int32_t)y, 0u) == 0u) {
            x++;
        }
        if (x >= g->width) {
            break;
        }
        x0 = x;
        while (x < g->width && gard_grid_get(g, (int32_t)x, (int32_t)y, 0u) != 0u) {
            x++;
        }
        if (e != NULL) {
            put_varint(e, x0 - end);
            put_varint(e, x - x0);
        }
        end = x;
        n++;
    }
    return n;
}

gard_status_t gard_map_codec_encode(const gard_map_t *map, uint8_t *out, size_t cap,
                                       size_t *len)
{
    enc_t e;
    uint32_t y = 0u;
    const gard_grid_t *g;
    if (map == NULL || out == NULL || len == NULL || map->grid.index == NULL ||
        map->grid.bits != 1u) {
        return GARD_EINVAL;
    }
    g = &map->grid;
    e.out = out;
    e.cap = cap;
    e.len = 0u;
    e.full = 0;
    if (cap < 1u) {
        return GARD_ENOMEM;
    }
    out[e.len++] = GARD_MAP_CODEC_FORMAT_RLE;
    while (y < g->height && !e.full) {
        uint32_t n = row_runs(g, y, NULL);
        if (n == 0u) {
            uint32_t y1 = y + 1u;
            while (y1 < g->height && row_runs(g, y1, NULL) == 0u) {
                y1++;
            }
            put_varint(&e, 0u);
            put_varint(&e, y1 - y - 1u);
            y = y1;
        } else {
            put_varint(&e, n);
            (void)row_runs(g, y, &e); /* n, counted above; e.full is checked after the loop */
            y++;
        }
    }
    if (e.full) {
        return GARD_ENOMEM;
    }
    *len = e.len;
    return GARD_OK;
}
