/* Counted silencing of fd 2 (quiet.h). */
#include "quiet.h"

#include <fcntl.h>
#include <pthread.h>
#include <stdio.h>
#include <unistd.h>

static pthread_mutex_t mu = PTHREAD_MUTEX_INITIALIZER;
static int users, saved = -1;

void nc_quiet_stderr_begin(void)
{
    pthread_mutex_lock(&mu);
    if (users++ == 0) {
        fflush(stderr);
        int nul = open("/dev/null", O_WRONLY);
        if (nul >= 0) {
            saved = dup(2);
            if (saved >= 0)
                dup2(nul, 2);
            close(nul);
        }
    }
    pthread_mutex_unlock(&mu);
}

void nc_quiet_stderr_end(void)
{
    pthread_mutex_lock(&mu);
    if (--users == 0 && saved >= 0) {
        fflush(stderr);
        dup2(saved, 2);
        close(saved);
        saved = -1;
    }
    pthread_mutex_unlock(&mu);
}
