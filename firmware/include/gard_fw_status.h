/*
 * gard_fw_status.h - the firmware's status codes.
 *
 * One error enum for the whole firmware: 0 is success, negative values are
 * errors, positive return values (where a function documents them) are
 * counts. The numeric values are the same as c_core's gard_status_t
 * (c_core/include/gard/gard_status.h); the two will be unified into one type.
 */
#ifndef GARD_FW_STATUS_H
#define GARD_FW_STATUS_H

typedef enum gard_fw_status {
    GARD_FW_OK = 0,
    GARD_FW_EINVAL = -1,   /* bad argument: NULL, NaN/Inf, out of range      */
    GARD_FW_ERANGE = -2,   /* a value is outside what can be represented     */
    GARD_FW_ENOMEM = -3,   /* a caller-provided buffer is too small          */
    GARD_FW_ESTATE = -4,   /* the call is not valid in the current state     */
    GARD_FW_ETIMEOUT = -5, /* a deadline passed                              */
    GARD_FW_EIO = -6       /* the peer or the hardware reported an error     */
} gard_fw_status_t;

#endif /* GARD_FW_STATUS_H */
