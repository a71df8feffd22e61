/* gard_status.c — names of the status codes. */
#include "gard/gard_status.h"

const char *gard_status_str(int status)
{
    switch (status) {
    case GARD_OK: return "ok";
    case GARD_EINVAL: return "invalid argument";
    case GARD_ERANGE: return "argument out of range";
    case GARD_ENOMEM: return "not enough caller memory";
    case GARD_ESTATE: return "not allowed in this state";
    case GARD_ETIMEOUT: return "timed out";
    case GARD_EIO: return "peripheral or peer error";
    default: return "unknown status";
    }
}
