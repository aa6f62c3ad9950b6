// SPDX-License-Identifier: Apache-2.0
/// @file bench/itk/itk_smooth.cc
/// @brief `curvflow-itk-smooth`: ITK 5.2's fourth-order level-set smoothing filters
/// (`itk::IsotropicFourthOrderLevelSetImageFilter`, `itk::AnisotropicFourthOrderLevelSetImageFilter`)
/// on a dense NRRD, timed, for `curvflow bench smooth` to race in the same run. Benchmark
/// only: built when ITK is found, linked by no curvflow library.
///
/// Usage:
///   curvflow-itk-smooth --input IN.nrrd --output OUT.nrrd [--filter iso|aniso]
///                       [--iterations N] [--conductance K] [--threads T]
///                       [--snapshots I1,I2,... --snapshot-prefix PREFIX]
///
/// Input: a 3D float NRRD holding a signed distance IN VOXELS, negative inside (curvflow's
/// convention; ITK's filters work on either sign convention since they only move the zero
/// crossing). The file's spacing, origin and direction are set aside and the filter runs on
/// unit voxels (ITK's fixed normal-diffusion step 0.5/3 and its CFL bound 1/6 assume a
/// spacing near 1); the output gets the input's geometry back. Output: the filter's output
/// (zero crossing = the smoothed surface; ITK's sparse-field layers hold distances in voxels
/// out to its NumberOfLayers, constant beyond).
///
/// What one ITK iteration is (itkSparseFieldFourthOrderLevelSetImageFilter.h,
/// itkLevelSetFunctionWithRefitTerm.hxx, itkFiniteDifferenceImageFilter.hxx): one pass of
/// FiniteDifferenceImageFilter's loop = one explicit refit step of phi on the active layer,
/// dphi/dt = |grad phi| (kappa_target - kappa) (upwinded as a propagation speed; kappa =
/// k1 + k2 in 1/voxel), with dt = min(1/6, (1/6) / max|speed|) voxel^2 (ITK's own CFL),
/// then the sparse-field layers are moved and re-distanced. kappa_target comes from
/// ProcessNormals: the normals of phi diffused on the surface by 25 explicit steps of 1/6
/// voxel^2 (ImplicitManifoldNormalVectorFilter), run at iteration 0, every 100 iterations
/// (MaxRefitIteration) and whenever the front leaves the band where the target is known.
/// "--iterations N" sets MaxFilterIteration = N (ITK's Halt() counts these passes); every
/// other parameter is ITK's default. The sum of the dt's (the refit's simulated time, voxel^2)
/// is reported.
///
/// Prints one line of JSON on stdout: the filter, parameters, Update() wall time (file IO
/// excluded, snapshot copies excluded), ms per iteration, the time spent in ProcessNormals,
/// how often it ran, the simulated time, the active-layer size (the voxels each iteration
/// updates), all layers' size, and per iteration the cumulative ms, dt and active-layer size.
/// Errors: one line on stderr `curvflow-itk-smooth: error: ...`, exit 1 (usage) or 2 (run:
/// unreadable input, no zero crossing, NaN/Inf in ITK's output); outputs are written under a
/// temporary name and renamed, and nothing is written when the run fails.
#include <itkAnisotropicFourthOrderLevelSetImageFilter.h>
#include <itkImage.h>
#include <itkImageFileReader.h>
#include <itkImageFileWriter.h>
#include <itkImageRegionConstIterator.h>
#include <itkIsotropicFourthOrderLevelSetImageFilter.h>
#include <itkMultiThreaderBase.h>
#include <itkNrrdImageIO.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <iomanip>
#include <iostream>
#include <set>
#include <sstream>
#include <stdexcept>
#include <string>
#include <unistd.h>
#include <vector>

namespace {

using Image = itk::Image<float, 3>;
using Clock = std::chrono::steady_clock;

double secondsSince(Clock::time_point t0) {
    return std::chrono::duration<double>(Clock::now() - t0).count();
}

struct UsageError : std::runtime_error {
    using std::runtime_error::runtime_error;
};

/// @brief ITK's filter with its protected steps timed and counted (nothing else changed).
template <class Base>
class Instrumented : public Base {
public:
    using Self = Instrumented;
    using Pointer = itk::SmartPointer<Self>;
    itkNewMacro(Self);

    double initSeconds = 0.0;      ///< Initialize(): the sparse-field layers from the input
    double normalsSeconds = 0.0;   ///< InitializeIteration() calls that ran ProcessNormals
    int normalCalls = 0;           ///< how often ProcessNormals ran
    double simulatedTime = 0.0;    ///< sum of dt (voxel^2)
    std::vector<double> dts;       ///< per iteration
    std::vector<std::size_t> active;  ///< active-layer size per iteration (voxels updated)

    std::size_t activeLayerSize() const { return this->m_Layers[0]->Size(); }
    std::size_t allLayersSize() const {
        std::size_t n = 0;
        for (const auto& layer : this->m_Layers) n += layer->Size();
        return n;
    }

protected:
    Instrumented() = default;
    using TimeStepType = typename Base::TimeStepType;

    void Initialize() override {
        const auto t0 = Clock::now();
        Base::Initialize();
        initSeconds += secondsSince(t0);
    }
    /// Mirrors the test in SparseFieldFourthOrderLevelSetImageFilter::InitializeIteration
    /// (same order, same short-circuit) to know whether this call runs ProcessNormals.
    void InitializeIteration() override {
        const bool normals = this->GetElapsedIterations() == 0 ||
                             mRefit == this->GetMaxRefitIteration() ||
                             this->GetRMSChange() <= this->GetRMSChangeNormalProcessTrigger() ||
                             this->ActiveLayerCheckBand();
        const auto t0 = Clock::now();
        Base::InitializeIteration();
        if (normals) {
            normalsSeconds += secondsSince(t0);
            ++normalCalls;
            mRefit = 0;
        }
        ++mRefit;
        active.push_back(activeLayerSize());
    }
    TimeStepType CalculateChange() override {
        const TimeStepType dt = Base::CalculateChange();
        simulatedTime += dt;
        dts.push_back(dt);
        return dt;
    }

private:
    unsigned int mRefit = 0;
};

struct Options {
    std::string input, output, filter = "iso", snapshotPrefix;
    int iterations = 20;
    int threads = 0;            ///< 0: ITK's default (all cores)
    double conductance = -1.0;  ///< < 0: ITK's default (0.2, aniso only)
    std::set<int> snapshots;
};

Options parse(int argc, char** argv) {
    Options o;
    auto value = [&](int& i) -> std::string {
        if (i + 1 >= argc) throw UsageError(std::string(argv[i]) + " needs a value");
        return argv[++i];
    };
    auto number = [](const std::string& flag, const std::string& s) {
        char* end = nullptr;
        const double v = std::strtod(s.c_str(), &end);
        if (s.empty() || *end != '\0' || !std::isfinite(v)) {
            throw UsageError(flag + ": '" + s + "' is not a number");
        }
        return v;
    };
    for (int i = 1; i < argc; ++i) {
        const std::string a = argv[i];
        if (a == "--input") o.input = value(i);
        else if (a == "--output") o.output = value(i);
        else if (a == "--filter") o.filter = value(i);
        else if (a == "--iterations") o.iterations = int(number(a, value(i)));
        else if (a == "--threads") o.threads = int(number(a, value(i)));
        else if (a == "--conductance") o.conductance = number(a, value(i));
        else if (a == "--snapshot-prefix") o.snapshotPrefix = value(i);
        else if (a == "--snapshots") {
            std::stringstream ss(value(i));
            for (std::string item; std::getline(ss, item, ',');) {
                o.snapshots.insert(int(number("--snapshots", item)));
            }
        } else if (a == "--help" || a == "-h") {
            std::cout << "usage: curvflow-itk-smooth --input IN.nrrd --output OUT.nrrd "
                         "[--filter iso|aniso] [--iterations N] [--conductance K] "
                         "[--threads T] [--snapshots I1,I2,... --snapshot-prefix PREFIX]\n"
                         "IN: float NRRD, signed distance in voxels (negative inside).\n";
            std::exit(0);
        } else {
            throw UsageError("unknown argument '" + a + "' (see --help)");
        }
    }
    if (o.input.empty()) throw UsageError("--input is required");
    if (o.output.empty()) throw UsageError("--output is required");
    if (o.filter != "iso" && o.filter != "aniso") {
        throw UsageError("--filter: '" + o.filter + "' is not iso or aniso");
    }
    if (o.iterations < 1) throw UsageError("--iterations must be >= 1");
    if (o.threads < 0) throw UsageError("--threads must be >= 0");
    if (o.conductance >= 0.0 && o.filter != "aniso") {
        throw UsageError("--conductance applies to --filter aniso only");
    }
    if (!o.snapshots.empty() && o.snapshotPrefix.empty()) {
        throw UsageError("--snapshots needs --snapshot-prefix");
    }
    for (int s : o.snapshots) {
        if (s < 1 || s > o.iterations) {
            throw UsageError("--snapshots: " + std::to_string(s) + " is not in 1.." +
                             std::to_string(o.iterations));
        }
    }
    return o;
}

/// Write through a temporary name in the same folder (keeps the .nrrd extension), then rename.
void writeAtomically(const Image* image, const std::string& path) {
    namespace fs = std::filesystem;
    const fs::path target(path);
    const fs::path tmp = target.parent_path() /
                         (".tmp-" + std::to_string(::getpid()) + "-" + target.filename().string());
    try {
        auto writer = itk::ImageFileWriter<Image>::New();
        writer->SetImageIO(itk::NrrdImageIO::New());
        writer->SetFileName(tmp.string());
        writer->SetInput(image);
        writer->Update();
        fs::rename(tmp, target);
    } catch (...) {
        std::error_code ec;
        fs::remove(tmp, ec);
        throw;
    }
}

/// The input level set, checked: every value finite and both signs present.
Image::Pointer readLevelSet(const std::string& path) {
    auto reader = itk::ImageFileReader<Image>::New();
    reader->SetImageIO(itk::NrrdImageIO::New());
    reader->SetFileName(path);
    try {
        reader->Update();
    } catch (const itk::ExceptionObject& e) {
        throw std::runtime_error("cannot read '" + path + "': " + e.GetDescription());
    }
    Image::Pointer phi = reader->GetOutput();
    phi->DisconnectPipeline();
    // Both signs must be present, and every value finite.
    bool neg = false, pos = false;
    for (itk::ImageRegionConstIterator<Image> it(phi, phi->GetBufferedRegion()); !it.IsAtEnd();
         ++it) {
        const float v = it.Get();
        if (!std::isfinite(v)) throw std::runtime_error("'" + path + "' holds NaN/Inf");
        neg |= v < 0.0f;
        pos |= v > 0.0f;
    }
    if (!(neg && pos)) {
        throw std::runtime_error("'" + path + "' has no zero crossing (one sign only)");
    }
    return phi;
}

/// The one JSON line on stdout: the filter, its parameters, the times and counts, and per
/// iteration the cumulative ms, dt and active-layer size.
template <class FilterPointer>
void printJson(const Options& o, const FilterPointer& filter, double updateSeconds,
               const std::vector<double>& cumulativeMs, const std::string& snapList) {
    const int n = int(filter->GetElapsedIterations());
    std::ostringstream j;
    j << std::setprecision(9) << "{\"tool\":\"curvflow-itk-smooth\",\"itk_version\":\""
      << ITK_VERSION_STRING << "\",\"filter\":\""
      << (o.filter == "iso" ? "IsotropicFourthOrderLevelSetImageFilter"
                            : "AnisotropicFourthOrderLevelSetImageFilter")
      << "\",\"input\":\"" << o.input << "\",\"output\":\"" << o.output
      << "\",\"iterations\":" << n << ",\"threads\":"
      << itk::MultiThreaderBase::GetGlobalDefaultNumberOfThreads()
      << ",\"normal_process_type\":" << filter->GetNormalProcessType()
      << ",\"normal_process_conductance\":" << filter->GetNormalProcessConductance()
      << ",\"max_refit_iteration\":" << filter->GetMaxRefitIteration()
      << ",\"max_normal_iteration\":" << filter->GetMaxNormalIteration()
      << ",\"curvature_band_width\":" << filter->GetCurvatureBandWidth()
      << ",\"number_of_layers\":" << filter->GetNumberOfLayers()
      << ",\"update_ms\":" << 1e3 * updateSeconds
      << ",\"ms_per_iteration\":" << (n ? 1e3 * updateSeconds / n : 0.0)
      << ",\"init_ms\":" << 1e3 * filter->initSeconds
      << ",\"normals_ms\":" << 1e3 * filter->normalsSeconds
      << ",\"normal_process_calls\":" << filter->normalCalls
      << ",\"simulated_time_voxels2\":" << filter->simulatedTime
      << ",\"active_layer_voxels\":" << filter->activeLayerSize()
      << ",\"layer_voxels\":" << filter->allLayersSize()
      << ",\"snapshots\":[" << snapList << "]";
    auto array = [&](const char* key, const auto& v) {
        j << ",\"" << key << "\":[";
        for (std::size_t i = 0; i < v.size(); ++i) j << (i ? "," : "") << v[i];
        j << "]";
    };
    array("cumulative_ms", cumulativeMs);
    array("dt", filter->dts);
    array("active", filter->active);
    j << "}";
    std::cout << j.str() << std::endl;
}

template <class Filter>
int run(const Options& o) {
    Image::Pointer phi = readLevelSet(o.input);
    // Run on unit voxels; give the geometry back afterwards.
    const Image::SpacingType spacing = phi->GetSpacing();
    const Image::PointType origin = phi->GetOrigin();
    const Image::DirectionType direction = phi->GetDirection();
    Image::SpacingType unit;
    unit.Fill(1.0);
    Image::DirectionType identity;
    identity.SetIdentity();
    phi->SetSpacing(unit);
    phi->SetDirection(identity);

    if (o.threads > 0) itk::MultiThreaderBase::SetGlobalDefaultNumberOfThreads(o.threads);
    auto filter = Filter::New();
    if (o.threads > 0) filter->SetNumberOfWorkUnits(o.threads);
    filter->SetInput(phi);
    filter->SetMaxFilterIteration(o.iterations);
    if (o.conductance >= 0.0) filter->SetNormalProcessConductance(o.conductance);

    // Snapshots: a deep copy of the output after the requested iterations (time excluded).
    std::vector<std::pair<int, Image::Pointer>> snaps;
    std::vector<double> cumulativeMs;
    double observerSeconds = 0.0;
    Clock::time_point start;
    filter->AddObserver(itk::IterationEvent(), [&](const itk::EventObject&) {
        const auto t0 = Clock::now();
        cumulativeMs.push_back(
            1e3 * (std::chrono::duration<double>(t0 - start).count() - observerSeconds));
        const int k = int(filter->GetElapsedIterations());
        if (o.snapshots.count(k)) {
            const Image* now = filter->GetOutput();
            auto deep = Image::New();
            deep->SetRegions(now->GetBufferedRegion());
            deep->CopyInformation(now);
            deep->Allocate();
            std::copy(now->GetBufferPointer(),
                      now->GetBufferPointer() + now->GetBufferedRegion().GetNumberOfPixels(),
                      deep->GetBufferPointer());
            snaps.emplace_back(k, deep);
        }
        observerSeconds += secondsSince(t0);
    });

    start = Clock::now();
    try {
        filter->Update();
    } catch (const itk::ExceptionObject& e) {
        throw std::runtime_error(std::string("ITK filter failed: ") + e.GetDescription());
    }
    const double updateSeconds = secondsSince(start) - observerSeconds;

    Image::Pointer out = filter->GetOutput();
    out->DisconnectPipeline();
    std::size_t nonFinite = 0;
    for (itk::ImageRegionConstIterator<Image> it(out, out->GetBufferedRegion()); !it.IsAtEnd();
         ++it) {
        nonFinite += !std::isfinite(it.Get());
    }
    if (nonFinite) {
        throw std::runtime_error("ITK's output holds " + std::to_string(nonFinite) +
                                 " NaN/Inf voxels (nothing written)");
    }
    auto restore = [&](Image* im) {
        im->SetSpacing(spacing);
        im->SetOrigin(origin);
        im->SetDirection(direction);
    };
    restore(out);
    writeAtomically(out, o.output);
    std::ostringstream snapList;
    for (auto& [k, im] : snaps) {
        restore(im);
        std::ostringstream name;
        name << o.snapshotPrefix << std::setw(4) << std::setfill('0') << k << ".nrrd";
        writeAtomically(im, name.str());
        snapList << (snapList.tellp() > 0 ? "," : "") << '"' << name.str() << '"';
    }

    printJson(o, filter, updateSeconds, cumulativeMs, snapList.str());
    return 0;
}

/// ITK's exception texts span several lines; an error is one line.
std::string oneLine(std::string s) {
    for (char& c : s) {
        if (c == '\n' || c == '\r' || c == '\t') c = ' ';
    }
    std::string out;
    for (char c : s) {
        if (c == ' ' && (out.empty() || out.back() == ' ')) continue;
        out += c;
    }
    while (!out.empty() && out.back() == ' ') out.pop_back();
    return out;
}

}  // namespace

int main(int argc, char** argv) {
    try {
        const Options o = parse(argc, argv);
        if (o.filter == "iso") {
            return run<Instrumented<itk::IsotropicFourthOrderLevelSetImageFilter<Image, Image>>>(o);
        }
        return run<Instrumented<itk::AnisotropicFourthOrderLevelSetImageFilter<Image, Image>>>(o);
    } catch (const UsageError& e) {
        std::cerr << "curvflow-itk-smooth: error: " << oneLine(e.what()) << "\n";
        return 1;
    } catch (const std::exception& e) {
        std::cerr << "curvflow-itk-smooth: error: " << oneLine(e.what()) << "\n";
        return 2;
    }
}
