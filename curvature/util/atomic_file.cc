// SPDX-License-Identifier: Apache-2.0
#include "curvature/util/atomic_file.h"

#include <signal.h>
#include <unistd.h>

#include <array>
#include <atomic>
#include <cerrno>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <sstream>
#include <vector>

#include "curvature/util/error.h"

namespace fs = std::filesystem;

namespace curvflow {

namespace {

fs::path temporaryBeside(const fs::path& path) {
    static std::atomic<unsigned> counter{0};
    std::ostringstream name;
    name << "." << path.filename().string() << ".tmp." << ::getpid() << "." << counter++;
    return path.parent_path() / name.str();
}

}  // namespace

void writeAtomically(const fs::path& path, const std::function<void(const fs::path&)>& write) {
    const fs::path folder = path.parent_path().empty() ? fs::path(".") : path.parent_path();
    std::error_code ec;
    if (!fs::is_directory(folder, ec)) {
        throw IoError(detail::concat(path.string(), ": output folder ", folder.string(),
                                     " does not exist"));
    }
    if (::access(folder.c_str(), W_OK) != 0) {
        throw IoError(detail::concat(path.string(), ": output folder ", folder.string(),
                                     " is not writable (", std::strerror(errno), ")"));
    }
    const fs::path tmp = temporaryBeside(path);
    try {
        write(tmp);
        if (!fs::exists(tmp, ec)) {
            throw IoError(detail::concat(path.string(), ": writer produced no file"));
        }
        fs::rename(tmp, path, ec);
        if (ec) {
            throw IoError(detail::concat(path.string(), ": cannot rename temporary file into place (",
                                         ec.message(), ")"));
        }
    } catch (...) {
        fs::remove(tmp, ec);
        throw;
    }
}

std::size_t removeStaleTemporaries(const fs::path& dir) {
    std::error_code ec;
    std::vector<fs::path> stale;
    for (const auto& e : fs::directory_iterator(dir, ec)) {
        // ".NAME.tmp.PID.N": parse PID and N from the end, so that NAME may hold dots
        const std::string name = e.path().filename().string();
        const std::size_t lastDot = name.rfind('.');
        if (name.size() < 2 || name[0] != '.' || lastDot == std::string::npos || lastDot == 0) continue;
        const std::size_t pidDot = name.rfind('.', lastDot - 1);
        if (pidDot == std::string::npos || pidDot < 5) continue;
        const std::string counter = name.substr(lastDot + 1), pid = name.substr(pidDot + 1, lastDot - pidDot - 1);
        const auto digits = [](const std::string& t) {
            return !t.empty() && t.size() < 10 && t.find_first_not_of("0123456789") == std::string::npos;
        };
        if (!digits(counter) || !digits(pid) || name.compare(pidDot - 4, 4, ".tmp") != 0) continue;
        const pid_t writer = static_cast<pid_t>(std::stol(pid));
        // kill(pid, 0) probes without signalling; EPERM means alive under another user
        if (writer == ::getpid() || ::kill(writer, 0) == 0 || errno == EPERM) continue;
        stale.push_back(e.path());
    }
    std::size_t removed = 0;
    for (const auto& p : stale) removed += fs::remove(p, ec) ? 1 : 0;
    return removed;
}

void writeFileAtomically(const fs::path& path, const std::string& contents) {
    writeAtomically(path, [&](const fs::path& tmp) {
        std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
        if (!out) throw IoError(detail::concat(path.string(), ": cannot open for writing"));
        out.write(contents.data(), static_cast<std::streamsize>(contents.size()));
        out.flush();
        if (!out) throw IoError(detail::concat(path.string(), ": write failed (disk full?)"));
    });
}

std::string readFile(const fs::path& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw IoError(detail::concat(path.string(), ": cannot open for reading"));
    std::ostringstream ss;
    ss << in.rdbuf();
    if (in.bad()) throw IoError(detail::concat(path.string(), ": read failed"));
    return ss.str();
}

// ---- SHA-256 (FIPS 180-4), small and dependency-free: used for input checksums ----
namespace {

class Sha256 {
public:
    void update(const unsigned char* data, std::size_t n) {
        for (std::size_t i = 0; i < n; ++i) {
            mBlock[mBlockLen++] = data[i];
            if (mBlockLen == 64) {
                compress();
                mBlockLen = 0;
            }
        }
        mBits += 8ull * n;
    }
    std::string hex() {
        const std::uint64_t bits = mBits;
        const unsigned char pad = 0x80;
        update(&pad, 1);
        const unsigned char zero = 0;
        while (mBlockLen != 56) update(&zero, 1);
        unsigned char len[8];
        for (int i = 0; i < 8; ++i) len[i] = static_cast<unsigned char>(bits >> (56 - 8 * i));
        update(len, 8);
        static const char* digits = "0123456789abcdef";
        std::string out;
        for (std::uint32_t h : mH) {
            for (int i = 7; i >= 0; --i) out += digits[(h >> (4 * i)) & 0xf];
        }
        return out;
    }

private:
    static std::uint32_t rotr(std::uint32_t x, int n) { return (x >> n) | (x << (32 - n)); }
    void compress() {
        static const std::uint32_t k[64] = {
            0x428a2f98, 0x71374491, 0xb5c0fbcf, 0xe9b5dba5, 0x3956c25b, 0x59f111f1, 0x923f82a4,
            0xab1c5ed5, 0xd807aa98, 0x12835b01, 0x243185be, 0x550c7dc3, 0x72be5d74, 0x80deb1fe,
            0x9bdc06a7, 0xc19bf174, 0xe49b69c1, 0xefbe4786, 0x0fc19dc6, 0x240ca1cc, 0x2de92c6f,
            0x4a7484aa, 0x5cb0a9dc, 0x76f988da, 0x983e5152, 0xa831c66d, 0xb00327c8, 0xbf597fc7,
            0xc6e00bf3, 0xd5a79147, 0x06ca6351, 0x14292967, 0x27b70a85, 0x2e1b2138, 0x4d2c6dfc,
            0x53380d13, 0x650a7354, 0x766a0abb, 0x81c2c92e, 0x92722c85, 0xa2bfe8a1, 0xa81a664b,
            0xc24b8b70, 0xc76c51a3, 0xd192e819, 0xd6990624, 0xf40e3585, 0x106aa070, 0x19a4c116,
            0x1e376c08, 0x2748774c, 0x34b0bcb5, 0x391c0cb3, 0x4ed8aa4a, 0x5b9cca4f, 0x682e6ff3,
            0x748f82ee, 0x78a5636f, 0x84c87814, 0x8cc70208, 0x90befffa, 0xa4506ceb, 0xbef9a3f7,
            0xc67178f2};
        std::uint32_t w[64];
        for (int i = 0; i < 16; ++i) {
            w[i] = (std::uint32_t(mBlock[4 * i]) << 24) | (std::uint32_t(mBlock[4 * i + 1]) << 16) |
                   (std::uint32_t(mBlock[4 * i + 2]) << 8) | std::uint32_t(mBlock[4 * i + 3]);
        }
        for (int i = 16; i < 64; ++i) {
            const std::uint32_t s0 = rotr(w[i - 15], 7) ^ rotr(w[i - 15], 18) ^ (w[i - 15] >> 3);
            const std::uint32_t s1 = rotr(w[i - 2], 17) ^ rotr(w[i - 2], 19) ^ (w[i - 2] >> 10);
            w[i] = w[i - 16] + s0 + w[i - 7] + s1;
        }
        std::uint32_t a = mH[0], b = mH[1], c = mH[2], d = mH[3], e = mH[4], f = mH[5], g = mH[6],
                      h = mH[7];
        for (int i = 0; i < 64; ++i) {
            const std::uint32_t s1 = rotr(e, 6) ^ rotr(e, 11) ^ rotr(e, 25);
            const std::uint32_t ch = (e & f) ^ (~e & g);
            const std::uint32_t t1 = h + s1 + ch + k[i] + w[i];
            const std::uint32_t s0 = rotr(a, 2) ^ rotr(a, 13) ^ rotr(a, 22);
            const std::uint32_t mj = (a & b) ^ (a & c) ^ (b & c);
            const std::uint32_t t2 = s0 + mj;
            h = g; g = f; f = e; e = d + t1; d = c; c = b; b = a; a = t1 + t2;
        }
        mH[0] += a; mH[1] += b; mH[2] += c; mH[3] += d;
        mH[4] += e; mH[5] += f; mH[6] += g; mH[7] += h;
    }
    std::array<std::uint32_t, 8> mH{0x6a09e667, 0xbb67ae85, 0x3c6ef372, 0xa54ff53a,
                                    0x510e527f, 0x9b05688c, 0x1f83d9ab, 0x5be0cd19};
    unsigned char mBlock[64] = {};
    std::size_t mBlockLen = 0;
    std::uint64_t mBits = 0;
};

}  // namespace

std::string sha256(const std::string& bytes) {
    Sha256 h;
    h.update(reinterpret_cast<const unsigned char*>(bytes.data()), bytes.size());
    return h.hex();
}

std::string sha256File(const fs::path& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw IoError(detail::concat(path.string(), ": cannot open for checksum"));
    Sha256 h;
    std::array<char, 1 << 16> buf;
    while (in) {
        in.read(buf.data(), buf.size());
        h.update(reinterpret_cast<const unsigned char*>(buf.data()),
                 static_cast<std::size_t>(in.gcount()));
    }
    if (in.bad()) throw IoError(detail::concat(path.string(), ": read failed during checksum"));
    return h.hex();
}

}  // namespace curvflow
