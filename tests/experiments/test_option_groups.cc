// SPDX-License-Identifier: Apache-2.0
/// @file tests/experiments/test_option_groups.cc
/// @brief The option groups shared by the commands (experiments/common/option_groups.h):
/// every command that takes an option of a group takes it from the group (one heading, one
/// description), no command declares a group's option on its own, the defaults are each
/// command's, and `--help` shows the groups.
#include <gtest/gtest.h>

#include <map>
#include <set>
#include <string>
#include <vector>

#include "experiments/cli/cli.h"
#include "experiments/common/option_groups.h"
#include "tests/support/process.h"

using namespace curvflow::experiments;
using curvflow::test::runCurvflow;

namespace {

/// One option as a command declares it.
struct Declared {
    std::string command;  ///< "experiment crease"
    std::string name;     ///< "--inside"
    std::string group;    ///< its --help heading
    std::string description, defaultText;
    bool required = false;
};

void collect(const CLI::App& app, const std::string& path, std::vector<Declared>& out) {
    for (const CLI::Option* o : app.get_options()) {
        if (!o->nonpositional() || o->get_single_name() == "help") continue;
        out.push_back({path, "--" + o->get_single_name(), o->get_group(), o->get_description(),
                       o->get_default_str(), o->get_required()});
    }
    for (const CLI::App* sub : app.get_subcommands({})) {
        collect(*sub, path.empty() ? sub->get_name() : path + " " + sub->get_name(), out);
    }
}

std::vector<Declared> everyOption() {
    CommandLine cli;
    std::vector<Declared> all;
    for (const CLI::App* sub : cli.app().get_subcommands({})) collect(*sub, sub->get_name(), all);
    return all;
}

const std::vector<std::string>& sharedGroups() {
    static const std::vector<std::string> g = {kInputGroup,  kEvolverGroup, kFrameGroup,
                                               kOutputGroup, kTimingGroup,  kMeasureGroup};
    return g;
}

bool isShared(const std::string& group) {
    for (const std::string& g : sharedGroups())
        if (g == group) return true;
    return false;
}

const Declared* find(const std::vector<Declared>& all, const std::string& command,
                     const std::string& name) {
    for (const Declared& d : all)
        if (d.command == command && d.name == name) return &d;
    return nullptr;
}

}  // namespace

TEST(OptionGroups, EachSharedOptionHasOneDescriptionInEveryCommand) {
    const std::vector<Declared> all = everyOption();
    // (group, option) -> description -> the commands declaring it so
    std::map<std::pair<std::string, std::string>, std::map<std::string, std::set<std::string>>> seen;
    std::map<std::string, std::set<std::string>> commandsOfGroup;
    for (const Declared& d : all) {
        if (!isShared(d.group)) continue;
        seen[{d.group, d.name}][d.description].insert(d.command);
        commandsOfGroup[d.group].insert(d.command);
    }
    for (const auto& [option, descriptions] : seen) {
        EXPECT_EQ(descriptions.size(), 1u) << option.second << " in group " << option.first
                                           << " has " << descriptions.size()
                                           << " descriptions";
    }
    // every group is shared by at least two commands (else it would not be a group)
    for (const std::string& g : sharedGroups()) {
        EXPECT_GE(commandsOfGroup[g].size(), 2u) << g;
    }
    // the commands that take each group today
    EXPECT_EQ(commandsOfGroup[kInputGroup],
              (std::set<std::string>{"probe", "render", "smooth", "experiment crease",
                                     "experiment uncertainty"}));
    EXPECT_EQ(commandsOfGroup[kEvolverGroup],
              (std::set<std::string>{"smooth", "experiment crease"}));
    EXPECT_EQ(commandsOfGroup[kFrameGroup],
              (std::set<std::string>{"probe", "render", "experiment crease",
                                     "experiment uncertainty", "experiment filters",
                                     "bench render"}));
    // every command that writes takes --out from the output group
    for (const char* c : {"probe", "render", "smooth", "experiment crease",
                          "experiment uncertainty", "experiment convergence",
                          "experiment filters", "experiment collect", "bench probe",
                          "bench render", "bench smooth"}) {
        const Declared* out = find(all, c, "--out");
        ASSERT_NE(out, nullptr) << c;
        EXPECT_EQ(out->group, kOutputGroup) << c;
    }
}

TEST(OptionGroups, NoCommandDeclaresAGroupsOptionOnItsOwn) {
    const std::vector<Declared> all = everyOption();
    std::set<std::string> groupNames;
    for (const Declared& d : all)
        if (isShared(d.group)) groupNames.insert(d.name);
    // Today's options of the same name and another meaning (the grammar is not unified yet):
    // bench smooth's scene size and run length, probe's view direction for kv and ndotv (not
    // a camera), and the convergence study's list of filter sets.
    const std::set<std::pair<std::string, std::string>> otherMeaning = {
        {"bench smooth", "--voxels"},
        {"bench smooth", "--iterations"},
        {"probe", "--view"},
        {"experiment convergence", "--filters"}};
    for (const Declared& d : all) {
        if (isShared(d.group) || !groupNames.count(d.name)) continue;
        EXPECT_TRUE(otherMeaning.count({d.command, d.name}))
            << d.command << " declares " << d.name << " itself (group heading '" << d.group
            << "'), not through its option group";
    }
    for (const auto& [command, name] : otherMeaning) {
        const Declared* d = find(all, command, name);
        ASSERT_NE(d, nullptr) << command << " " << name;
        EXPECT_FALSE(isShared(d->group)) << command << " " << name;
    }
}

// The groups take each command's default as it was before they existed: a later unification
// of the grammar changes these on purpose, not by accident.
TEST(OptionGroups, EachCommandKeepsItsDefaults) {
    const std::vector<Declared> all = everyOption();
    struct Expected {
        std::string command, name, defaultText;
        bool required;
    };
    const std::vector<Expected> expected = {
        {"probe", "--input", "", true},
        {"probe", "--inside", "", true},
        {"probe", "--filters", "bspline3", false},
        {"probe", "--measures", "k1,k2", false},
        {"probe", "--out", "", true},
        {"render", "--input", "", true},
        {"render", "--inside", "lower", false},
        {"render", "--iso", "0", false},
        {"render", "--voxels", "128", false},
        {"render", "--size", "512x512", false},
        {"render", "--up", "0,1,0", false},
        {"render", "--shading", "gooch", false},
        {"render", "--out", "", false},
        {"smooth", "--inside", "higher", false},
        {"smooth", "--voxels", "128", false},
        {"smooth", "--method", "iso", false},
        {"smooth", "--iterations", "0", false},
        {"smooth", "--dt-factor", "0.9", false},
        {"smooth", "--normal-every", "method", false},
        {"smooth", "--renorm-scheme", "method", false},
        {"smooth", "--save-every", "0", false},
        {"smooth", "--out", "", true},
        {"experiment crease", "--input", "scene:csg,voxels=48,noise=0.3,seed=7", false},
        {"experiment crease", "--inside", "higher", false},
        {"experiment crease", "--voxels", "96", false},
        {"experiment crease", "--method", "aniso", false},
        {"experiment crease", "--iterations", "40", false},
        {"experiment crease", "--size", "256x256", false},
        {"experiment crease", "--view", "0.9,-1.4,1.0", false},
        {"experiment crease", "--color-max", "0.5", false},
        {"experiment crease", "--save-every", "10", false},
        {"experiment crease", "--out", "out/crease", false},
        {"experiment uncertainty", "--input", "", false},
        {"experiment uncertainty", "--inside", "higher", false},
        {"experiment uncertainty", "--size", "256x256", false},
        {"experiment uncertainty", "--view", "0,1,0.2", false},
        {"experiment uncertainty", "--up", "0,0,1", false},
        {"experiment uncertainty", "--color-max", "0", false},
        {"experiment uncertainty", "--out", "out/uncertainty", false},
        {"experiment filters", "--size", "128x128", false},
        {"experiment filters", "--repeats", "3", false},
        {"experiment filters", "--out", "out/filters", false},
        {"experiment convergence", "--out", "out/convergence", false},
        {"experiment collect", "--out", "", true},
        {"bench probe", "--measures", "k1", false},
        {"bench probe", "--repeats", "3", false},
        {"bench probe", "--out", "out/bench-probe", false},
        {"bench render", "--size", "512x512", false},
        {"bench render", "--repeats", "3", false},
        {"bench render", "--out", "out/bench-render", false},
        {"bench smooth", "--out", "out/bench-smooth", false},
    };
    for (const Expected& e : expected) {
        const Declared* d = find(all, e.command, e.name);
        ASSERT_NE(d, nullptr) << e.command << " " << e.name;
        EXPECT_EQ(d->defaultText, e.defaultText) << e.command << " " << e.name;
        EXPECT_EQ(d->required, e.required) << e.command << " " << e.name;
    }
    // options a command does not take stay off it (the groups add only what it asks for)
    for (const auto& [command, name] :
         std::vector<std::pair<std::string, std::string>>{{"probe", "--iso"},
                                                          {"experiment uncertainty", "--iso"},
                                                          {"experiment crease", "--time"},
                                                          {"experiment crease", "--eye"},
                                                          {"render", "--view"},
                                                          {"render", "--color-max"}}) {
        EXPECT_EQ(find(all, command, name), nullptr) << command << " " << name;
    }
}

// The program's own --help: each command lists its group options under the group's heading,
// with the group's description.
TEST(OptionGroups, HelpShowsEachGroupUnderItsHeading) {
    const std::vector<Declared> all = everyOption();
    std::map<std::string, std::vector<const Declared*>> byCommand;
    for (const Declared& d : all)
        if (isShared(d.group)) byCommand[d.command].push_back(&d);
    ASSERT_GE(byCommand.size(), 10u);
    for (const auto& [command, options] : byCommand) {
        const auto r = runCurvflow(command + " --help");
        ASSERT_EQ(r.exitCode, 0) << command;
        for (const Declared* d : options) {
            const std::size_t heading = r.out.find("\n" + d->group + ":\n");
            ASSERT_NE(heading, std::string::npos) << command << ": no heading " << d->group;
            // the section: from its heading to the blank line that ends it
            const std::size_t end = r.out.find("\n\n", heading + 1);
            const std::string section = r.out.substr(heading, end - heading);
            // "  --name TYPE" or, with a short form, "  -x,--name TYPE"
            std::size_t at = section.find("\n  " + d->name + " ");
            if (at == std::string::npos) at = section.find("," + d->name + " ");
            EXPECT_NE(at, std::string::npos) << command << ": " << d->name << " not under "
                                             << d->group << "\n" << r.out;
            EXPECT_NE(section.find(d->description, at), std::string::npos)
                << command << ": " << d->name << "'s description";
        }
    }
}
