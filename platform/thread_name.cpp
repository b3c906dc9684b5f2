#include "platform/thread_name.h"

#include <cstring>

#if defined(__linux__)
#include <pthread.h>
#endif

namespace sr::platform {

void name_thread(std::thread& thread, const char* name) {
#if defined(__linux__)
  // pthread_setname_np refuses names over 15 characters (ERANGE): cut them.
  char cut[16];
  std::strncpy(cut, name, sizeof cut - 1);
  cut[sizeof cut - 1] = '\0';
  pthread_setname_np(thread.native_handle(), cut);
#else
  (void)thread, (void)name;
#endif
}

}  // namespace sr::platform
