/* test_status.c - the firmware's status codes equal c_core's gard_status_t
 * value for value, so the two can be unified without changing behaviour.
 * Built only when the c_core target exists. */
#include "gard/gard_status.h"
#include "gard_fw_status.h"
#include "test_util.h"

/* compile-time: a negative array size if any pair differs */
typedef char same_ok[(GARD_FW_OK == (int)GARD_OK) ? 1 : -1];
typedef char same_einval[(GARD_FW_EINVAL == (int)GARD_EINVAL) ? 1 : -1];
typedef char same_erange[(GARD_FW_ERANGE == (int)GARD_ERANGE) ? 1 : -1];
typedef char same_enomem[(GARD_FW_ENOMEM == (int)GARD_ENOMEM) ? 1 : -1];
typedef char same_estate[(GARD_FW_ESTATE == (int)GARD_ESTATE) ? 1 : -1];
typedef char same_etimeout[(GARD_FW_ETIMEOUT == (int)GARD_ETIMEOUT) ? 1 : -1];
typedef char same_eio[(GARD_FW_EIO == (int)GARD_EIO) ? 1 : -1];

static void test_values(void)
{
    CHECK_EQ(sizeof(same_ok) + sizeof(same_einval) + sizeof(same_erange) + sizeof(same_enomem) +
                 sizeof(same_estate) + sizeof(same_etimeout) + sizeof(same_eio),
             7);
    CHECK(gard_status_str(GARD_FW_ETIMEOUT) != NULL);
}

int main(void)
{
    RUN(test_values);
    return test_summary("status");
}
