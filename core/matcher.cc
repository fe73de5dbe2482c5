#include "core/matcher.h"

// PLACEHOLDER (issue 10): backends are being written.
