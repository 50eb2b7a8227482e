// tlpm.hpp: header-only C++17 wrapper of tlpm.h. Move-only RAII handles (tlpm::Geometry,
// tlpm::Client) whose calls return a tlpm::Status value: no exception is needed, and the header
// compiles with -fno-exceptions. Where exceptions are on, tlpm::check(status) throws
// tlpm::Error for callers who prefer that.
//
// The calls take the C API's row-major arrays as pointer and row count (see tlpm.h and
// docs/c.md for the layouts); each gives the same bits as its C function.
#ifndef TLPM_HPP
#define TLPM_HPP

#include <cstddef>
#include <cstdint>
#include <string_view>
#include <utility>

#include "tlpm.h"

#if defined(__cpp_exceptions) || defined(__EXCEPTIONS)
#include <stdexcept>
#include <string>
#endif

namespace tlpm {

// The result of a call: TLPM_OK or a TLPM_ERR_* code, with the thread's message on failure.
class Status {
  public:
    Status() noexcept = default;
    explicit Status(int code) noexcept : code_(code) {}
    // TLPM_OK or a TLPM_ERR_* code.
    int code() const noexcept { return code_; }
    bool ok() const noexcept { return code_ == TLPM_OK; }
    explicit operator bool() const noexcept { return ok(); }
    // The calling thread's last error message (meaningful when !ok(), until the next failure).
    std::string_view message() const noexcept { return ok() ? std::string_view() : std::string_view(tlpm_last_error()); }

  private:
    int code_ = TLPM_OK;
};

// A robot geometry. Immutable once made: share it (by reference) among threads freely.
class Geometry {
  public:
    Geometry() noexcept = default;
    ~Geometry() { tlpm_geometry_free(g_); }
    Geometry(Geometry&& o) noexcept : g_(std::exchange(o.g_, nullptr)) {}
    Geometry& operator=(Geometry&& o) noexcept {
        if (this != &o) {
            tlpm_geometry_free(g_);
            g_ = std::exchange(o.g_, nullptr);
        }
        return *this;
    }
    Geometry(const Geometry&) = delete;
    Geometry& operator=(const Geometry&) = delete;

    // The embedded default geometry.
    static Status make_default(Geometry& out) noexcept { return out.reset_with(tlpm_geometry_default); }
    // The geometry of a TOML file.
    static Status load(const char* toml_path, Geometry& out) noexcept {
        tlpm_geometry* g = nullptr;
        Status s(tlpm_geometry_load(toml_path, &g));
        if (s) out = Geometry(g);
        return s;
    }

    bool valid() const noexcept { return g_ != nullptr; }
    const tlpm_geometry* get() const noexcept { return g_; }
    // The fingerprint a server checks requests against (0 for an empty handle).
    std::uint64_t fingerprint() const noexcept {
        std::uint64_t f = 0;
        (void)tlpm_geometry_fingerprint(g_, &f);
        return f;
    }

    // The operations in the calling thread (see tlpm.h for the layouts).
    Status ik(const double* poses, std::size_t n, double* l, double* phi, std::uint32_t* status) const noexcept {
        return Status(tlpm_ik(g_, poses, n, l, phi, status));
    }
    // IK with other working modes (three ints, each 1 or -1).
    Status ik(const double* poses, std::size_t n, const int (&modes)[3], double* l, double* phi,
              std::uint32_t* status) const noexcept {
        return Status(tlpm_ik_modes(g_, poses, n, modes, l, phi, status));
    }
    Status fk_all(const double* inputs, std::size_t n, double* poses, std::uint32_t* slot_status,
                  std::uint32_t* status) const noexcept {
        return Status(tlpm_fk_all(g_, inputs, n, poses, slot_status, status));
    }
    Status fk_track(const double* inputs, const double* hints, std::size_t n, double* poses,
                    std::uint32_t* status) const noexcept {
        return Status(tlpm_fk_track(g_, inputs, hints, n, poses, status));
    }
    Status jacobian(const double* poses, std::size_t n, double* jacobian, std::uint32_t* status) const noexcept {
        return Status(tlpm_jacobian(g_, poses, n, jacobian, status));
    }
    Status check(const double* poses, std::size_t n, double* check, std::uint32_t* status) const noexcept {
        return Status(tlpm_check(g_, poses, n, check, status));
    }

  private:
    friend class Client;
    explicit Geometry(tlpm_geometry* g) noexcept : g_(g) {}
    Status reset_with(int (*make)(tlpm_geometry**)) noexcept {
        tlpm_geometry* g = nullptr;
        Status s(make(&g));
        if (s) *this = Geometry(g);
        return s;
    }
    tlpm_geometry* g_ = nullptr;
};

// A connection to a tlpm-server, bound to the thread that connected it.
class Client {
  public:
    Client() noexcept = default;
    ~Client() { tlpm_client_free(c_); }
    Client(Client&& o) noexcept : c_(std::exchange(o.c_, nullptr)) {}
    Client& operator=(Client&& o) noexcept {
        if (this != &o) {
            tlpm_client_free(c_);
            c_ = std::exchange(o.c_, nullptr);
        }
        return *this;
    }
    Client(const Client&) = delete;
    Client& operator=(const Client&) = delete;

    // Connects to the server on `service`; timeout_s = 0 keeps the default (10 s).
    static Status connect(const char* service, Client& out, double timeout_s = 0.0) noexcept {
        tlpm_client_options o{timeout_s};
        tlpm_client* c = nullptr;
        Status s(tlpm_client_connect_with(service, &o, &c));
        if (s) out = Client(c);
        return s;
    }

    bool valid() const noexcept { return c_ != nullptr; }
    tlpm_client* get() const noexcept { return c_; }
    // The geometry the server serves.
    Status geometry(Geometry& out) const noexcept {
        tlpm_geometry* g = nullptr;
        Status s(tlpm_client_geometry(c_, &g));
        if (s) out = Geometry(g);
        return s;
    }

    // The operations through the server (the same arguments as Geometry's).
    Status ik(const double* poses, std::size_t n, double* l, double* phi, std::uint32_t* status) noexcept {
        return Status(tlpm_client_ik(c_, poses, n, l, phi, status));
    }
    Status ik(const double* poses, std::size_t n, const int (&modes)[3], double* l, double* phi,
              std::uint32_t* status) noexcept {
        return Status(tlpm_client_ik_modes(c_, poses, n, modes, l, phi, status));
    }
    Status fk_all(const double* inputs, std::size_t n, double* poses, std::uint32_t* slot_status,
                  std::uint32_t* status) noexcept {
        return Status(tlpm_client_fk_all(c_, inputs, n, poses, slot_status, status));
    }
    Status fk_track(const double* inputs, const double* hints, std::size_t n, double* poses,
                    std::uint32_t* status) noexcept {
        return Status(tlpm_client_fk_track(c_, inputs, hints, n, poses, status));
    }
    Status jacobian(const double* poses, std::size_t n, double* jacobian, std::uint32_t* status) noexcept {
        return Status(tlpm_client_jacobian(c_, poses, n, jacobian, status));
    }
    Status check(const double* poses, std::size_t n, double* check, std::uint32_t* status) noexcept {
        return Status(tlpm_client_check(c_, poses, n, check, status));
    }

  private:
    explicit Client(tlpm_client* c) noexcept : c_(c) {}
    tlpm_client* c_ = nullptr;
};

#if defined(__cpp_exceptions) || defined(__EXCEPTIONS)
// A failed call as an exception (only where exceptions are enabled).
class Error : public std::runtime_error {
  public:
    explicit Error(const Status& s) : std::runtime_error(std::string(s.message())), code_(s.code()) {}
    int code() const noexcept { return code_; }

  private:
    int code_;
};

// Throws Error unless `s` is ok.
inline void check(const Status& s) {
    if (!s) throw Error(s);
}
#endif

}  // namespace tlpm

#endif  // TLPM_HPP
