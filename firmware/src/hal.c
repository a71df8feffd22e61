/* hal.c - validation of a port's gard_hal_t. */
#include "gard_hal.h"

#include <stddef.h>

gard_fw_status_t gard_hal_check(const gard_hal_t *hal)
{
    if (hal == NULL || hal->gpio_write == NULL || hal->gpio_read == NULL ||
        hal->now_us == NULL || hal->delay_us == NULL || hal->can_send == NULL ||
        hal->can_receive == NULL || hal->watchdog_kick == NULL ||
        hal->critical_enter == NULL || hal->critical_exit == NULL) {
        return GARD_FW_EINVAL;
    }
    return GARD_FW_OK;
}
