#include "runner.h"

namespace runner {

Test* head = 0;
int checks_failed = 0;
int quiet_after = 10;

void fail(const char* file, int line, const char* expr) {
    if (checks_failed < quiet_after) printf("    %s:%d: CHECK(%s) failed\n", file, line, expr);
    ++checks_failed;
}

}  // namespace runner

int main() {
    // registration order is reversed: run in source order
    runner::Test* rev = 0;
    while (runner::head) {
        runner::Test* t = runner::head;
        runner::head = t->next;
        t->next = rev;
        rev = t;
    }
    int passed = 0, failed = 0;
    for (runner::Test* t = rev; t; t = t->next) {
        runner::checks_failed = 0;
        t->fn();
        if (runner::checks_failed) {
            printf("FAIL %s (%d failed checks)\n", t->name, runner::checks_failed);
            ++failed;
        } else {
            printf("ok   %s\n", t->name);
            ++passed;
        }
    }
    printf("%d passed, %d failed\n", passed, failed);
    return failed ? 1 : 0;
}
