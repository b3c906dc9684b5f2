#pragma once
// Errors are values. Every stage returns a Status; "not ready" (Again) and
// "end of stream" (Eof) are values too, never exceptions.
#include <string>
#include <utility>

namespace sr {

enum class StatusCode {
  kOk = 0,
  kAgain,            // not ready: feed me / drain me
  kEof,              // end of stream, nothing more will come
  kInvalidArgument,  // bad option or input that does not fit
  kIoError,          // file missing, unreadable, unwritable
  kUnsupported,      // a valid input we do not handle
  kNoMemory,         // a pool is full or a size exceeds a limit
  kInternal,         // a bug or a library failure
  kCancelled,        // stopped on request: a signal, the user's quit
  kReconfigure,      // the stream changed shape: reopen what depends on it, then go on
};

class Status {
 public:
  Status() = default;
  Status(StatusCode code, std::string message) : code_(code), message_(std::move(message)) {}
  static Status ok() { return {}; }
  static Status eof() { return {StatusCode::kEof, "end of stream"}; }
  static Status again() { return {StatusCode::kAgain, "not ready"}; }

  bool is_ok() const { return code_ == StatusCode::kOk; }
  bool is_eof() const { return code_ == StatusCode::kEof; }
  bool is_again() const { return code_ == StatusCode::kAgain; }
  StatusCode code() const { return code_; }
  const std::string& message() const { return message_; }

 private:
  StatusCode code_ = StatusCode::kOk;
  std::string message_;
};

inline Status invalid_argument(std::string m) { return {StatusCode::kInvalidArgument, std::move(m)}; }
inline Status io_error(std::string m) { return {StatusCode::kIoError, std::move(m)}; }
inline Status unsupported(std::string m) { return {StatusCode::kUnsupported, std::move(m)}; }
inline Status internal_error(std::string m) { return {StatusCode::kInternal, std::move(m)}; }

}  // namespace sr

// Propagates a non-ok Status out of the calling function.
#define SR_RETURN_IF_ERROR(expr)          \
  do {                                    \
    ::sr::Status sr_status_ = (expr);     \
    if (!sr_status_.is_ok()) return sr_status_; \
  } while (0)
